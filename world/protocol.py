"""The World protocol: what the runtime needs of any scenario's world.

In the manner of PettingZoo's ``ParallelEnv`` and OpenSpiel's simultaneous-move games,
simpler than each: a world is reset with a seed, tells each agent only what that agent
senses, takes one step from the joint action, and says when the episode is over. The world
*process* (:mod:`world.node`) serves any object with this shape; it never looks inside a
payload.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from comms.payload import Payload, Schema


class World(Protocol):
    """One episode at a time of a scenario's world.

    Attributes:
        schema: the scenario's payloads.
        n_agents: how many agents act in it.
        dt_s: simulated seconds per tick (real-time runs tick every ``dt_s / speed``).
    """

    schema: Schema
    n_agents: int
    dt_s: float

    @property
    def tick(self) -> int:
        """Ticks since :meth:`reset`."""
        ...

    def reset(self, seed: int) -> None:
        """Start an episode; ``seed`` is all its randomness."""
        ...

    def observe(self, agent: int) -> Payload:
        """What ``agent`` senses now (a payload of ``schema.obs``)."""
        ...


    def step(self, actions: Sequence[Payload | None]) -> None:
        """Advance one tick with every agent's action; ``None`` for an agent whose action
        was late or missing: the world applies its own rule for it."""
        ...

    def done(self) -> bool:
        """Whether the episode ended at the current tick."""
        ...

    def record(self) -> dict[str, NDArray[np.generic]]:
        """The current tick's recorded columns (``schema.record``), one value per agent."""
        ...
