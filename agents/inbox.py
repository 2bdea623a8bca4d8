"""What one decoy hears from the others in one episode, through its incoming links.

Every state message from decoy ``src`` passes the link ``src → me``: the seeded
:class:`~comms.links.UnreliableLinks` decides whether it is lost, delayed (delivered a
number of ticks later), duplicated or reordered. The inbox keeps, for each other decoy,
the freshest state delivered (and its age), and knows, in lock-step, exactly which
messages are due at each tick, so that a decoy waits for those and no others.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from comms.links import UnreliableLinks, Verdict
from comms.messages import AgentState, PeerState
from comms.params import NetworkParams
from comms.topology import in_range
from world.dynamics import heading_steps
from world.params import WorldParams

Heard = AgentState | PeerState


@dataclass
class LinkCount:
    """Counts of one incoming link."""

    sent: int = 0
    delivered: int = 0
    dropped: int = 0
    duplicated: int = 0
    delayed: int = 0

    def row(self, src: int) -> tuple[int, int, int, int, int, int]:
        return (src, self.sent, self.delivered, self.dropped, self.duplicated, self.delayed)


def decoy_position(ft: np.ndarray, attacker: np.ndarray, offset_m: float) -> np.ndarray:
    """The decoy on the segment FT → attacker, ``offset_m`` from its FT."""
    d = attacker - ft
    length = math.hypot(float(d[0]), float(d[1]))
    return ft + offset_m * d / length if length > 0.0 else ft.copy()


@dataclass
class Inbox:
    """The incoming side of decoy ``me`` in one episode."""

    me: int
    n: int
    world: WorldParams
    network: NetworkParams
    links: UnreliableLinks | None
    history: dict[int, dict[int, Heard]] = field(default_factory=dict)
    heard_ticks: dict[int, list[int]] = field(default_factory=dict)  # sorted keys of history
    arrived: set[tuple[int, int]] = field(default_factory=set)
    pending: list[tuple[int, AgentState]] = field(default_factory=list)
    counts: dict[int, LinkCount] = field(default_factory=dict)
    untallied: list[tuple[int, int, Verdict | None]] = field(default_factory=list)
    events: list[tuple[int, int, str, int]] = field(default_factory=list)
    tick: int = -1
    own: AgentState | None = None
    hold: Callable[[float, AgentState, int], None] | None = None

    def _count(self, src: int) -> LinkCount:
        c = self.counts.get(src)
        if c is None:
            c = self.counts[src] = LinkCount()
        return c

    def arrive(self, msg: AgentState) -> bool:
        """A message from the network; True if it was delivered now.

        A message is counted (and its link events logged) once this decoy reaches its
        tick: a state sent ahead for a tick the episode never has is not counted, so the
        counts never depend on how late in an episode's last tick a message arrived.
        """
        src = msg.agent
        if self.links is None:
            self._tally(msg.tick, src, None)
            return self._deliver(msg, count=False)
        if not self.links.adj[src, self.me]:
            return False
        verdict = self.links.decide(src, self.me, msg.tick)
        if verdict.deliver and self.network.topology.name == "range":
            own = self.own
            if own is not None and not in_range(
                decoy_position(msg.ft, msg.attacker, self.world.decoy_offset_m),
                decoy_position(own.ft, own.attacker, self.world.decoy_offset_m),
                self.network.topology.radius_m,
            ):
                verdict = Verdict(False, "out_of_range")
        self._tally(msg.tick, src, verdict)
        if not verdict.deliver:
            return False
        delay = verdict.delay_ticks
        if verdict.duplicate:
            self.pending.append((msg.tick + delay + 1, msg))
        if self.hold is not None and verdict.delay_ms > 0.0:
            self.hold(verdict.delay_ms, msg, delay)  # real time: held on the wall clock
            return False
        return self.route(msg, delay)

    def _tally(self, tick: int, src: int, verdict: Verdict | None) -> None:
        if tick > self.tick:
            self.untallied.append((tick, src, verdict))
            return
        count = self._count(src)
        count.sent += 1
        if verdict is None:  # the ideal network: delivered as sent
            count.delivered += 1
            return
        if not verdict.deliver:
            count.dropped += 1
            self.events.append((tick, src, verdict.reason, 0))
            return
        delay = verdict.delay_ticks
        if delay > 0:
            count.delayed += 1
            self.events.append((tick, src, "reordered" if verdict.reordered else "delayed",
                                delay))
        if verdict.duplicate:
            count.duplicated += 1
            self.events.append((tick, src, "duplicated", delay + 1))

    def route(self, msg: AgentState, delay_ticks: int) -> bool:
        """Deliver now if due by the current tick, else hold until its tick."""
        if msg.tick + delay_ticks <= self.tick:
            return self._deliver(msg)
        self.pending.append((msg.tick + delay_ticks, msg))
        return False

    def _deliver(self, msg: AgentState, count: bool = True) -> bool:
        if count:
            self._count(msg.agent).delivered += 1
        self.arrived.add((msg.agent, msg.tick))
        self._keep(msg)
        if self.network.relay:
            for peer in msg.relayed:
                if peer.agent != self.me:
                    self._keep(peer)
        return True

    def _keep(self, heard: Heard) -> None:
        states = self.history.setdefault(heard.agent, {})
        if heard.tick not in states:
            bisect.insort(self.heard_ticks.setdefault(heard.agent, []), heard.tick)
        states[heard.tick] = heard

    def latest(self, j: int, tick: int) -> Heard | None:
        """The freshest state of decoy j heard for a tick no later than ``tick``.

        A decoy may already have shared its state for the next tick; it is not used before
        its time, so what a decoy knows at a tick never depends on scheduling.
        """
        ticks = self.heard_ticks.get(j)
        if not ticks:
            return None
        k = bisect.bisect_right(ticks, tick)
        return self.history[j][ticks[k - 1]] if k else None

    def advance(self, tick: int) -> None:
        """Move to ``tick``: deliver what the links held back until now."""
        self.tick = tick
        if self.untallied:
            now = [u for u in self.untallied if u[0] <= tick]
            self.untallied = [u for u in self.untallied if u[0] > tick]
            for u in now:
                self._tally(*u)
        due = [m for at, m in self.pending if at <= tick]
        self.pending = [(at, m) for at, m in self.pending if at > tick]
        for msg in sorted(due, key=lambda m: m.tick):
            self._deliver(msg)

    def expected(self, tick: int) -> set[tuple[int, int]]:
        """The (src, seq) messages the links deliver at ``tick`` (lock-step)."""
        if self.links is None:
            return {(j, tick) for j in range(self.n) if j != self.me}
        out: set[tuple[int, int]] = set()
        horizon = self.links.max_delay_ticks()
        for src in range(self.n):
            if src == self.me or not self.links.adj[src, self.me]:
                continue
            for seq in range(max(0, tick - horizon), tick + 1):
                v = self.links.decide(src, self.me, seq)
                if v.deliver and seq + v.delay_ticks == tick:
                    out.add((src, seq))
        return out

    def missing(self, tick: int, expected: set[tuple[int, int]]) -> int:
        """How many expected messages have not arrived."""
        if self.network.topology.name == "range":
            expected = {e for e in expected if e[1] < tick}  # range is decided on arrival
        return len(expected - self.arrived)

    def ages(self, tick: int) -> tuple[int, ...]:
        """Per decoy, how many ticks old the freshest state heard is (-1: never; 0: me)."""
        out = []
        for j in range(self.n):
            heard = self.latest(j, tick)
            out.append(0 if j == self.me else -1 if heard is None else tick - heard.tick)
        return tuple(out)

    def estimate(
        self, j: int, tick: int
    ) -> tuple[np.ndarray, int, np.ndarray, float, float] | None:
        """Decoy j's state at ``tick`` as this decoy believes it: the freshest heard, or
        extrapolated from it along its last heading and speed (dead reckoning)."""
        heard = self.latest(j, tick)
        if heard is None:
            return None
        ft, att = heard.ft, heard.attacker
        age = tick - heard.tick
        if age > 0 and self.network.peer_estimate == "dead_reckoning":
            step = heading_steps(self.world)[heard.heading]
            ft = ft + age * step
            v = self.world.dt_s * self.world.attacker_speed_mps
            att = att + age * v * np.array([math.cos(heard.gamma), math.sin(heard.gamma)])
        return ft, heard.heading, att, heard.gamma, heard.los

    def take_events(self) -> tuple[tuple[int, int, str, int], ...]:
        """The link events since the last call."""
        out, self.events = tuple(self.events), []
        return out

    def forget(self, before: int) -> None:
        """Drop bookkeeping older than tick ``before`` (keeping each decoy's latest)."""
        self.arrived = {a for a in self.arrived if a[1] >= before}
        for j, states in self.history.items():
            ticks = self.heard_ticks[j]
            k = max(0, bisect.bisect_left(ticks, before) - 1)  # keep the latest before
            for t in ticks[:k]:
                del states[t]
            del ticks[:k]
