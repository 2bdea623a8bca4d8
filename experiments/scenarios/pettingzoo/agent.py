"""An agent of a PettingZoo environment served by :class:`~world.PettingZooWorld`:
it runs a policy of the user's, over whatever the network lets it hear.

A policy is any callable ``policy(obs, peers, space, rng) -> action``: ``obs`` the
agent's own flattened observation, ``peers`` what it last heard of each peer (a
:class:`~agents.protocol.Heard` whose ``data["obs"]`` is that peer's observation, with its
age), ``space`` its Gymnasium action space and ``rng`` a generator seeded for this agent
and episode. The default, :func:`random_policy`, samples the space uniformly.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from agents.protocol import Decision, Heard
from comms.payload import Payload
from experiments.scenarios.pettingzoo.world import PettingZooParams, import_object, schema

Policy = Callable[[np.ndarray, Mapping[int, Heard], Any, np.random.Generator], Any]


def random_policy(obs: np.ndarray, peers: Mapping[int, Heard], space: Any,
                  rng: np.random.Generator) -> Any:
    """A uniform sample of the action space, from the agent's own generator."""
    n = getattr(space, "n", None)
    if n is not None:
        return int(rng.integers(int(n)))
    return rng.uniform(space.low, space.high).astype(np.float64)


class PolicyParams(BaseModel):
    """Which policy the agents run."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    policy: str = Field("experiments.scenarios.pettingzoo.agent:random_policy",
                        description="policy(obs, peers, space, rng) -> action, "
                        "as package.module:attribute")


class PolicyAgent:
    """Agent ``agent`` of the environment, running the configured policy."""

    def __init__(self, world: PettingZooParams, learner: PolicyParams, agent: int) -> None:
        env = world.make()
        try:
            self.space = env.action_space(env.possible_agents[agent])
        finally:
            env.close()
        self.schema = schema(world)
        self.policy: Policy = import_object(learner.policy)
        self._rng = np.random.default_rng(0)

    def start(self, seed: np.random.SeedSequence) -> None:
        """This episode's generator."""
        self._rng = np.random.default_rng(seed)

    def share(self, tick: int, obs: Payload) -> Payload:
        """Its own observation."""
        return {"obs": obs["obs"]}

    def act(self, tick: int, obs: Payload, peers: Mapping[int, Heard]) -> Decision:
        """The policy's action on what this agent sees and heard."""
        action = self.policy(obs["obs"], peers, self.space, self._rng)
        value = int(action) if getattr(self.space, "n", None) is not None else np.asarray(
            action, dtype=np.float64)
        return Decision({"action": value}, {"reward_seen": float(obs["reward"])})

    def save(self) -> Payload:
        """A policy keeps no state that decoynet knows of."""
        return {}

    def load(self, saved: Payload) -> None:
        """Nothing to resume."""
