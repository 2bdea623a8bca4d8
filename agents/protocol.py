"""The Agent protocol: what the runtime needs of any learner.

In the manner of dora's operators, simpler: an agent is handed its observation and what
it last heard from each peer (with the age of each), and returns its action, what it
reports of its learning, and what it shares with its peers. The agent *process*
(:mod:`agents.node`) hosts any object with this shape, over any network, topology and
faults; it never looks inside a payload.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple, Protocol

import numpy as np

from comms.payload import Payload, Schema


class Heard(NamedTuple):
    """A peer's freshest share: its data, the tick it is for, and its age at the tick
    asked about (0: current)."""

    data: Payload
    tick: int
    age: int


class Call(NamedTuple):
    """One agent's :meth:`Agent.act` call: the tick, its observation, its peers as heard."""

    tick: int
    obs: Payload
    peers: Mapping[int, Heard]


@dataclass(frozen=True, slots=True)
class Decision:
    """What an agent does at one tick.

    Attributes:
        action: sent to the world (``schema.action``).
        report: recorded beside it (``schema.report``).
        forecast: its share for the next tick, if it already knows it: sent now, so its
            peers have it one network hop sooner; sent again at the next tick only if what
            it shares then differs.
    """

    action: Payload
    report: Payload = field(default_factory=dict)
    forecast: Payload | None = None


class Agent(Protocol):
    """One agent of a scenario, episode after episode.

    Attributes:
        schema: the scenario's payloads.
    """

    schema: Schema

    def start(self, seed: np.random.SeedSequence) -> None:
        """A new episode begins for this agent; ``seed`` is all its randomness in it."""
        ...

    def share(self, tick: int, obs: Payload) -> Payload:
        """What this agent tells its peers at ``tick``, given what it senses."""
        ...

    def act(self, tick: int, obs: Payload, peers: Mapping[int, Heard]) -> Decision:
        """Act on the observation and on the freshest share heard from each peer.

        ``peers`` lacks a peer never heard from. Ticks may be skipped (a real-time run, a
        rejoin); the agent sees it from ``tick``.
        """
        ...

    def save(self) -> Payload:
        """This agent's learning state, for a checkpoint."""
        ...

    def load(self, saved: Payload) -> None:
        """Resume from a checkpoint's :meth:`save`, at the next :meth:`act`."""
        ...


def act_together(agents: Sequence[Agent], calls: Sequence[Call]) -> list[Decision]:
    """The acts of several agents of one process at one moment.

    Agents of one class that defines ``act_together(agents, calls)`` (a classmethod
    returning one decision per call, each what :meth:`Agent.act` would have returned) act
    in one call of it, a learner's step batched over them; any others act one by one.
    """
    kinds = {type(a) for a in agents}
    together = getattr(kinds.pop(), "act_together", None) if len(kinds) == 1 else None
    if together is None or len(agents) == 1:
        return [a.act(*call) for a, call in zip(agents, calls, strict=True)]
    decisions: list[Decision] = together(agents, calls)
    return decisions


class AgentBase:
    """Defaults for an agent that keeps nothing between episodes and shares nothing:
    subclass it, set ``schema`` and write :meth:`act` (and :meth:`share`, if it shares)."""

    schema: Schema

    def __init__(self, world: Any, learner: Any, agent: int) -> None:
        self.world, self.learner, self.agent = world, learner, agent

    def start(self, seed: np.random.SeedSequence) -> None:
        """Nothing to reset."""

    def share(self, tick: int, obs: Payload) -> Payload:
        """Nothing to share."""
        return {}

    def act(self, tick: int, obs: Payload, peers: Mapping[int, Heard]) -> Decision:
        """The action: to be written by the subclass."""
        raise NotImplementedError

    def save(self) -> Payload:
        """Nothing to save."""
        return {}

    def load(self, saved: Payload) -> None:
        """Nothing to resume."""
