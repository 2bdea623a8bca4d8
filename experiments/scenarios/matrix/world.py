"""Repeated normal-form games as a :class:`~world.protocol.World`.

Each round every player picks an action; the world scores the joint play and tells each
player only its own payoff, never what the others played (the players learn that from one
another, over the agent-to-agent network). A player whose action is late or missing plays
its previous action again (its first action: 0). The world records each round's joint
play, the payoffs, and the coarse-correlated-equilibrium gap of the play so far.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, model_validator

from comms.payload import Field as PayloadField
from comms.payload import Payload, Schema
from experiments.scenarios.matrix.games import BUILTIN, GAME_NAMES, Game, random_game, read_nfg

SCHEMA_NAME = "matrix"
SCHEMA_VERSION = 1


class MatrixParams(BaseModel):
    """The game and the length of an episode."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    game: str = Field("shapley", description=f"one of {', '.join(GAME_NAMES)}, or a Gambit "
                      "strategic-form file (.nfg)")
    rounds: int = Field(20_000, ge=1, le=10_000_000, description="rounds per episode")
    players: int = Field(3, ge=1, le=16, description="random: number of players")
    actions: int = Field(3, ge=1, le=64, description="random: actions per player")
    game_seed: int = Field(0, ge=0, description="random: seed of the payoffs")
    dt_s: float = Field(0.01, gt=0.0, description="simulated seconds per round (real time)")

    @model_validator(mode="after")
    def _known_game(self) -> MatrixParams:
        if self.game not in GAME_NAMES and not self.game.endswith(".nfg"):
            raise ValueError(f"game {self.game!r}: choose one of {', '.join(GAME_NAMES)}, "
                             "or a path to an .nfg file")
        self.load()  # a malformed file is refused with its line, now
        return self

    def load(self) -> Game:
        """The game these parameters name."""
        return _load(self.game, self.players, self.actions, self.game_seed)

    @property
    def n_agents(self) -> int:
        """One agent per player."""
        return self.load().n_players


@functools.lru_cache(maxsize=64)
def _load(name: str, players: int, actions: int, seed: int) -> Game:
    if name == "random":
        return random_game(players, actions, seed)
    if name in BUILTIN:
        return BUILTIN[name]
    return read_nfg(Path(name))


def schema(game: Game) -> Schema:
    """The payloads of a repeated ``game``."""
    most = max(game.n_actions)
    play = PayloadField("i", (), 0, most)
    return Schema(
        name=SCHEMA_NAME, version=SCHEMA_VERSION,
        obs={"round": PayloadField("i"), "payoff": PayloadField("f")},
        action={"play": play},
        share={"played": PayloadField("i", (), -1, most)},
        report={"regret": PayloadField("f")},
        record={"play": PayloadField("i"), "payoff": PayloadField("f"),
                "cce_gap": PayloadField("f")},
    )


class MatrixWorld:
    """One episode of ``rounds`` rounds of a game."""

    def __init__(self, params: MatrixParams) -> None:
        self.params = params
        self.game = params.load()
        self.schema = schema(self.game)
        self.n_agents = self.game.n_players
        self.dt_s = params.dt_s
        self._tick = 0
        self._last = np.zeros(self.n_agents, dtype=np.int64)
        self._payoff = np.zeros(self.n_agents)
        self._played = False
        self._deviation = [np.zeros(a) for a in self.game.n_actions]

    @property
    def tick(self) -> int:
        """Rounds played."""
        return self._tick

    def reset(self, seed: int) -> None:
        """A new episode (the game itself is fixed; the randomness is the players')."""
        self._tick, self._played = 0, False
        self._last[:] = 0
        self._payoff[:] = 0.0
        self._deviation = [np.zeros(a) for a in self.game.n_actions]

    def observe(self, agent: int) -> Payload:
        """The round, and the agent's own payoff in the last one."""
        return {"round": self._tick, "payoff": float(self._payoff[agent])}

    def step(self, actions: Sequence[Payload | None]) -> None:
        """Score one round; a missing player repeats its last action."""
        for i, action in enumerate(actions):
            if action is not None:
                self._last[i] = min(int(action["play"]), self.game.n_actions[i] - 1)
        joint = tuple(int(a) for a in self._last)
        profile: tuple[Any, ...] = (slice(None), *joint)
        self._payoff = self.game.payoffs[profile].copy()
        for i in range(self.n_agents):  # running Σ_t uᵢ(θ, a₋ᵢ) − uᵢ(a), for the CCE gap
            others: tuple[Any, ...] = (slice(None), *joint[:i], *joint[i + 1:])
            u = np.moveaxis(self.game.payoffs[i], i, 0)[others]
            self._deviation[i] += u - u[joint[i]]
        self._tick += 1
        self._played = True

    def done(self) -> bool:
        """After ``rounds`` rounds."""
        return self._tick >= self.params.rounds

    def cce_gap(self) -> float:
        """The CCE gap of the empirical distribution of the rounds so far."""
        if not self._tick:
            return 0.0
        return max(0.0, max(float(d.max()) for d in self._deviation) / self._tick)

    def record(self) -> dict[str, NDArray[np.generic]]:
        """The last round's joint play and payoffs (play -1 before the first), and the
        CCE gap of the play so far."""
        play = self._last if self._played else np.full(self.n_agents, -1, dtype=np.int64)
        return {"play": play.copy(), "payoff": self._payoff.copy(),
                "cce_gap": np.full(self.n_agents, self.cce_gap())}
