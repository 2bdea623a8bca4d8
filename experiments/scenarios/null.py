"""The cheapest possible scenario: a world and agents that do no work at all.

Each agent senses one float, shares it with its peers and returns a constant action; the
world never changes but for its tick. Every part of the runtime still runs: the handshake,
observations, shares over the configured topology and faults, actions checked against the
schema, the trace, the links and the decisions recorded. What a run of it costs is what
the runtime costs (``decoynet bench`` times it as ``runtime_null``), and it is the
smallest complete example of a scenario::

    decoynet run --scenario null --set world.ticks=2000
    decoynet run --inprocess --scenario null
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from agents.protocol import AgentBase, Decision, Heard
from comms.payload import Field as PayloadField
from comms.payload import Payload, Schema
from experiments.scenarios import NoParams, Scenario

SCHEMA = Schema("null", 1, obs={"x": PayloadField("f")}, action={"a": PayloadField("i", (), 0, 2)},
                share={"x": PayloadField("f")}, report={}, record={"x": PayloadField("f")})


class NullParams(BaseModel):
    """The ``[world]`` table of the null scenario."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    n_agents: int = Field(4, ge=1, le=4096, description="how many agents")
    ticks: int = Field(400, ge=1, description="ticks per episode")
    dt_s: float = Field(0.1, gt=0.0, description="simulated seconds per tick")


class NullWorld:
    """A world where nothing happens: agent i always senses ``x = i``."""

    schema = SCHEMA

    def __init__(self, params: NullParams) -> None:
        self.params, self.n_agents, self.dt_s = params, params.n_agents, params.dt_s
        self._obs = [{"x": float(i)} for i in range(self.n_agents)]
        self._record = {"x": np.arange(self.n_agents, dtype=np.float64)}
        self.tick = 0

    def reset(self, seed: int) -> None:
        """Back to tick 0 (there is nothing random to seed)."""
        self.tick = 0

    def observe(self, agent: int) -> Payload:
        """Always the same."""
        return self._obs[agent]

    def step(self, actions: Sequence[Payload | None]) -> None:
        """Only the tick moves."""
        self.tick += 1

    def done(self) -> bool:
        """At tick ``ticks - 1``: the world records the tick at which it is done (and
        steps no more), so an episode has ``ticks`` ticks, 0 to ``ticks - 1``."""
        return self.tick >= self.params.ticks - 1

    def record(self) -> dict[str, np.ndarray]:
        """What each agent senses."""
        return self._record


class NullAgent(AgentBase):
    """Shares what it senses and always plays action 0.

    What it senses never changes, so it says its next tick's share with each action (the
    decision's ``forecast``): its peers have it before their next tick, and the action is
    the only message it sends a tick.
    """

    schema = SCHEMA

    def __init__(self, world: NullParams, learner: NoParams, agent: int) -> None:
        super().__init__(world, learner, agent)
        self._decision = Decision({"a": 0}, {}, {"x": float(agent)})

    def share(self, tick: int, obs: Payload) -> Payload:
        """What it senses."""
        return obs

    def act(self, tick: int, obs: Payload, peers: Mapping[int, Heard]) -> Decision:
        """Always the same."""
        return self._decision


SCENARIO = Scenario("null", NullParams, NoParams, NullWorld, NullAgent,
                    episode_ticks=lambda world: world.ticks)
