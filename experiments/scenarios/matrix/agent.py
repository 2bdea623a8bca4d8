"""A player of a repeated normal-form game as an :class:`~agents.protocol.Agent`:
:class:`~agents.regret.RegretMatcher` (ρ as in eq. (4), or regret matching+), or
:class:`~agents.regret.ConditionalRegretMatcher` (Hart & Mas-Colell 2000), learning from
the joint play it hears.

The world tells a player only its own payoff. Each player shares what it played over the
agent-to-agent network; its regrets for a round use what it heard of the others' plays in
that round. A play not heard in time (lost, late, or no link) is the last one heard
(``missing_play = "last"``; uniform when none was), or uniform over the player's actions
(``"uniform"``): the expected payoff under that belief enters the regrets.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from agents.protocol import Decision, Heard
from agents.regret import (
    F64,
    ConditionalRegretMatcher,
    RegretMatcher,
    RegretMatcherPlus,
    Rho,
)
from comms.payload import Payload
from experiments.scenarios.matrix.world import MatrixParams, schema


class MatrixLearnerParams(BaseModel):
    """How each player learns."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    rho: Rho = Field(
        None, description="regret discount ρ of eq. (4); None: ρ_t = 1/t (eq. (3))")
    variant: Literal["rm", "rm_plus", "conditional"] = Field(
        "rm", description="regret matching (to coarse correlated equilibria), regret "
        "matching+ (regrets clipped at 0), or conditional regret matching (to correlated "
        "equilibria; rho does not apply)")
    mu: float | None = Field(
        None, gt=0.0, description="conditional: the inertia μ; None: 2·max|uᵢ|·Aᵢ, above "
        "Hart & Mas-Colell's bound 2·max|uᵢ|·(Aᵢ − 1)")
    missing_play: Literal["last", "uniform"] = Field(
        "last", description="a play not heard in time: the last one heard, or uniform")


class MatrixPlayer:
    """Player ``agent`` of the game ``world`` names."""

    def __init__(self, world: MatrixParams, learner: MatrixLearnerParams, agent: int) -> None:
        self.game = world.load()
        self.learner = learner
        self.schema = schema(self.game)
        self.me = agent
        self._actions = self.game.n_actions
        self._rm = self._matcher(np.random.default_rng(0))
        self._last = -1
        self._saved: Payload | None = None

    def _matcher(self, rng: np.random.Generator) -> RegretMatcher | ConditionalRegretMatcher:
        k = self._actions[self.me]
        if self.learner.variant == "conditional":
            bound = float(np.abs(self.game.payoffs[self.me]).max())
            mu = self.learner.mu or (2.0 * bound * k if bound > 0.0 else 1.0)
            return ConditionalRegretMatcher(k, mu, rng=rng)
        cls = RegretMatcherPlus if self.learner.variant == "rm_plus" else RegretMatcher
        return cls(k, rho=self.learner.rho, rng=rng)

    def start(self, seed: np.random.SeedSequence) -> None:
        """Fresh regrets and the episode's generator of plays."""
        self._rm = self._matcher(np.random.default_rng(seed))
        self._last = -1

    def share(self, tick: int, obs: Payload) -> Payload:
        """What it played in the last round (-1 before the first)."""
        return {"played": self._last}

    def act(self, tick: int, obs: Payload, peers: Mapping[int, Heard]) -> Decision:
        """Learn from the last round as heard (eq. (3)/(4)), then play."""
        if self._saved is not None:
            saved, self._saved = self._saved, None
            self._rm.restore(saved["average"], int(saved["t"]))
            self._last = int(saved["last"])
        if self._last >= 0:
            beliefs = [self._belief(j, peers.get(j)) for j in range(self.game.n_players)
                       if j != self.me]
            self._rm.update(self.game.against(self.me, beliefs), self._last)
        self._last = self._rm.act()
        regret = float(self._rm.average_regret.max())
        return Decision({"play": self._last}, {"regret": regret}, {"played": self._last})

    def _belief(self, j: int, heard: Heard | None) -> F64:
        """Player j's play in the last round as this player believes it."""
        k = self._actions[j]
        played = -1 if heard is None else int(heard.data["played"])
        if played < 0 or played >= k or (heard is not None and heard.age > 0
                                          and self.learner.missing_play == "uniform"):
            return np.full(k, 1.0 / k)
        onehot: F64 = np.eye(k)[played]
        return onehot

    def save(self) -> Payload:
        """The average regrets, the update count and the last play."""
        return {"average": self._rm.average_regret, "t": self._rm.t, "last": self._last}

    def load(self, saved: Payload) -> None:
        """Resume from ``saved`` at the next :meth:`act`."""
        self._saved = saved
