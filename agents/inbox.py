"""What one agent hears from the others in one episode, through its incoming links.

Every share from agent ``src`` passes the link ``src → me``: the seeded
:class:`~comms.links.UnreliableLinks` decides whether it is lost, delayed (delivered a
number of ticks later), duplicated or reordered. The inbox keeps, for each other agent,
the freshest share delivered (and its age), and knows, in lock-step, exactly which
messages are due at each tick, so that an agent waits for those and no others. Under a
range-limited topology a share is heard only within ``radius_m`` of the sender: both
shares then carry the field the scenario locates an agent by (``position_field``,
:attr:`~experiments.scenarios.Scenario.position`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from agents.protocol import Heard
from comms.links import UnreliableLinks, Verdict
from comms.messages import LINK_COUNTS, Relayed, Share
from comms.params import NetworkParams
from comms.payload import Payload, same
from comms.topology import in_range

Kept = Share | Relayed
#: A share kept, of one kind or the other (see :func:`freshen`).
K = TypeVar("K", bound=Kept)
#: The messages an agent expects at a tick: by the tick they are for (seq), their senders.
Expected = dict[int, set[int]]


@dataclass
class LinkCount:
    """Counts of one incoming link, named as :data:`~comms.messages.LINK_COUNTS`."""

    sent: int = 0
    delivered: int = 0
    dropped: int = 0
    duplicated: int = 0
    delayed: int = 0

    def as_sent(self) -> None:
        """One message sent and delivered as sent (the ideal network)."""
        self.sent += 1
        self.delivered += 1

    def row(self, src: int) -> tuple[int, int, int, int, int, int]:
        """``(src, *LINK_COUNTS)``, a row of a :class:`~comms.messages.LinkReport`."""
        sent, delivered, dropped, duplicated, delayed = (getattr(self, k) for k in LINK_COUNTS)
        return (src, sent, delivered, dropped, duplicated, delayed)


@dataclass
class Inbox:
    """The incoming side of agent ``me`` in one episode."""

    me: int
    n: int
    network: NetworkParams
    impairment: UnreliableLinks | None
    # Per sender, the freshest share kept for a tick no later than this agent's; and the
    # shares kept for a later tick (a forecast said ahead), in the order they were kept.
    fresh: dict[int, Kept] = field(default_factory=dict)
    ahead: list[Kept] = field(default_factory=list)
    # By tick, the senders of the messages that arrived, and the data of the last message
    # of each off the network (by tick: forgetting a tick is one deletion).
    arrived_at: dict[int, set[int]] = field(default_factory=dict)
    seen: dict[int, dict[int, Payload]] = field(default_factory=dict)
    pending: list[tuple[int, Share]] = field(default_factory=list)
    counts: dict[int, LinkCount] = field(default_factory=dict)
    # By tick, the (src, verdict) of messages for a tick this agent has not reached.
    untallied: dict[int, list[tuple[int, Verdict | None]]] = field(default_factory=dict)
    events: list[tuple[int, int, str, int]] = field(default_factory=list)
    tick: int = -1
    own_position: NDArray[np.float64] | None = None
    hold: Callable[[float, Share, int], None] | None = None
    position_field: str = ""  # the scenario's, for a range-limited topology
    senders: list[int] = field(init=False)  # the other ends of the incoming links
    ranged: bool = field(init=False)  # the topology is range-limited
    relay: bool = field(init=False)  # the run relays the shares heard
    _latest: tuple[int, int, list[tuple[int, Kept]]] = field(init=False)  # tick, version, out
    _version: int = field(init=False)  # changes with every share kept

    def __post_init__(self) -> None:
        self._latest, self._version = (-1, -1, []), 0
        self.ranged = self.network.topology.name == "range"
        self.relay = self.network.relay
        if self.impairment is None:
            self.senders = [j for j in range(self.n) if j != self.me]
        else:
            linked = np.flatnonzero(self.impairment.adj[:, self.me]).tolist()
            self.senders = [j for j in linked if j != self.me]

    def _count(self, src: int) -> LinkCount:
        c = self.counts.get(src)
        if c is None:
            c = self.counts[src] = LinkCount()
        return c

    def arrive(self, msg: Share, waited_ms: float = 0.0) -> bool:
        """A message from the network, received ``waited_ms`` ago; True if it was delivered
        now.

        A message is counted (and its link events logged) once this agent reaches its
        tick: a state sent ahead for a tick the episode never has is not counted, so the
        counts never depend on how late in an episode's last tick a message arrived. In
        real time a latency runs from the message's receipt, however late it is taken in.
        """
        src, tick = msg.agent, msg.tick
        if not seen_first(self.seen, src, tick, msg.data):
            return False  # sent again on request: the links saw it once
        if self.impairment is None:  # delivered as sent, counted once its tick is reached
            if tick > self.tick:
                self._tally(tick, src, None)
            else:
                self._count(src).as_sent()
            return self._deliver(msg, count=False)
        if not self.impairment.adj[src, self.me]:
            return False
        verdict = self.impairment.decide(src, self.me, msg.tick)
        if verdict.deliver and self.ranged and not self._in_range(msg):
            verdict = Verdict(False, "out_of_range")
        self._tally(msg.tick, src, verdict)
        if not verdict.deliver:
            return False
        delay = verdict.delay_ticks
        if verdict.duplicate:
            self.pending.append((msg.tick + delay + 1, msg))
        if self.hold is not None and verdict.delay_ms > waited_ms:
            self.hold(verdict.delay_ms - waited_ms, msg, delay)  # on the wall clock
            return False
        return self.route(msg, delay)

    def _in_range(self, msg: Share) -> bool:
        """Whether the sender was within the radius (a share without a position, or before
        this agent has one, always is)."""
        theirs, mine = msg.data.get(self.position_field), self.own_position
        if theirs is None or mine is None:
            return True
        return bool(in_range(theirs, mine, self.network.topology.radius_m))

    def _tally(self, tick: int, src: int, verdict: Verdict | None) -> None:
        if tick > self.tick:
            ahead = self.untallied.get(tick)
            if ahead is None:
                ahead = self.untallied[tick] = []
            ahead.append((src, verdict))
            return
        count = self._count(src)
        if verdict is None:  # the ideal network: delivered as sent
            count.as_sent()
            return
        count.sent += 1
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

    def route(self, msg: Share, delay_ticks: int) -> bool:
        """Deliver now if due by the current tick, else hold until its tick."""
        if msg.tick + delay_ticks <= self.tick:
            return self._deliver(msg)
        self.pending.append((msg.tick + delay_ticks, msg))
        return False

    def _deliver(self, msg: Share, count: bool = True) -> bool:
        src = msg.agent
        if count:
            self._count(src).delivered += 1
        note_arrival(self.arrived_at, src, msg.tick)
        self._keep(msg)
        if self.relay:
            for peer in msg.relayed:
                self._keep(peer)
        return True

    def _keep(self, heard: Kept) -> None:
        if heard.agent == self.me:  # its own share, relayed back
            return
        if heard.tick > self.tick:
            self.ahead.append(heard)  # not used before its time
        else:
            freshen(self.fresh, heard)
        self._version += 1

    def latest(self, j: int, tick: int) -> Kept | None:
        """The freshest share of agent j heard for a tick no later than ``tick`` (this
        agent's tick or a later one).

        An agent may already have shared its forecast for the next tick; it is not used
        before its time, so what an agent knows at a tick never depends on scheduling.
        """
        if tick < self.tick:
            raise ValueError(f"tick {tick} has passed: the inbox is at tick {self.tick}")
        best = self.fresh.get(j)
        if tick > self.tick:
            for k in self.ahead:
                if k.agent == j and k.tick <= tick and (best is None or best.tick <= k.tick):
                    best = k
        return best

    def advance(self, tick: int) -> None:
        """Move to ``tick``: deliver what the links held back until now."""
        self.tick = tick
        for reached in list(self.untallied):  # a tick or two: no comprehension's frame
            if reached <= tick:
                for src, verdict in self.untallied.pop(reached):
                    if verdict is None:  # the ideal network (as _tally counts it)
                        self._count(src).as_sent()
                    else:
                        self._tally(reached, src, verdict)
        if self.ahead:  # the shares said ahead for the ticks reached
            later: list[Kept] = []
            for k in self.ahead:  # the freshest wins whatever the order; of a tick, the last
                if k.tick <= tick:
                    freshen(self.fresh, k)
                else:
                    later.append(k)
            if len(later) < len(self.ahead):
                self.ahead = later
                self._version += 1
        if self.pending:
            due = [m for at, m in self.pending if at <= tick]
            self.pending = [(at, m) for at, m in self.pending if at > tick]
            for msg in sorted(due, key=_tick_of):
                self._deliver(msg)

    def expected(self, tick: int, present: set[int]) -> Expected:
        """The messages the links deliver at ``tick`` from the agents ``present``
        (lock-step): the senders of each message tick (seq)."""
        if self.impairment is None or self.impairment.perfect:  # every link delivers as sent
            return {tick: present.intersection(self.senders)}
        out: Expected = {}
        horizon = self.impairment.max_delay_ticks()
        for src in (j for j in self.senders if j in present):
            for seq in range(max(0, tick - horizon), tick + 1):
                v = self.impairment.decide(src, self.me, seq)
                if v.deliver and seq + v.delay_ticks == tick:
                    out.setdefault(seq, set()).add(src)
        return out

    def missing(self, tick: int, expected: Expected) -> int:
        """How many expected messages have not arrived."""
        if self.ranged:  # range is decided on arrival
            expected = {seq: srcs for seq, srcs in expected.items() if seq < tick}
        return count_missing(self.arrived_at, expected)

    @property
    def arrived(self) -> set[tuple[int, int]]:
        """The (src, tick) of every message that arrived (and is not forgotten)."""
        return {(src, t) for t, srcs in self.arrived_at.items() for src in srcs}

    def heard(self, tick: int) -> dict[int, Heard]:
        """Each peer's freshest share for a tick no later than ``tick``, with its age."""
        made = tuple.__new__  # half the cost of Heard(...), whose __new__ is Python's
        return {j: made(Heard, (k.data, k.tick, tick - k.tick))
                for j, k in self.heard_latest(tick)}

    def used(self, tick: int) -> tuple[tuple[int, int, bool], ...]:
        """What :meth:`heard` gives at ``tick``, as a replay needs it: per peer heard from,
        ``(peer, tick of its share, whether that share was its forecast)``."""
        return tuple([(j, k.tick, k.said_ahead) for j, k in self.heard_latest(tick)])

    def relayable(self, tick: int) -> tuple[Relayed, ...]:
        """The freshest shares of the others, to forward when the run relays."""
        if not self.relay:
            return ()
        return tuple(Relayed(tick=k.tick, agent=j, data=k.data, said_ahead=k.said_ahead)
                     for j, k in self.heard_latest(tick))

    def heard_latest(self, tick: int) -> list[tuple[int, Kept]]:
        """``(j, share)`` for every other agent heard from by ``tick``, in the order of j
        (made once per tick and set of shares kept: an agent asks it thrice a tick)."""
        at, version, out = self._latest
        if at != tick or version != self._version:
            if tick == self.tick:
                out = sorted(self.fresh.items())
            else:
                heard = sorted({*self.fresh, *(k.agent for k in self.ahead)})
                out = [(j, k) for j in heard if (k := self.latest(j, tick)) is not None]
            self._latest = (tick, self._version, out)
        return out

    def take_events(self, tick: int) -> tuple[tuple[int, int, str, int], ...]:
        """The link events of messages for ticks before ``tick``, to report with the
        action of ``tick``. When an event was noticed depends on when its message arrived,
        before or after this agent's last act; by its next tick every message of the ticks
        before has come (lock-step), so an event is reported at the same tick in any
        process and over any transport."""
        if not self.events:
            return ()
        out = tuple(sorted(e for e in self.events if e[0] < tick))  # not arrival order
        if out:
            self.events = [e for e in self.events if e[0] >= tick]
        return out

    def forget(self, before: int) -> None:
        """Drop bookkeeping older than tick ``before`` (each agent's freshest share stays)."""
        if self.impairment is not None:
            self.impairment.forget(before)
        forget_ticks(before, self.arrived_at, self.seen)


def _tick_of(kept: Kept) -> int:
    return kept.tick


def seen_first(seen: dict[int, dict[int, Payload]], src: int, tick: int, data: Payload
               ) -> bool:
    """Keep ``data``, what ``src`` shared for ``tick``, as its last for that tick in
    ``seen``; False for a message sent again (the same data as its last for that tick)."""
    by_src = seen.get(tick)
    if by_src is None:
        by_src = seen[tick] = {}
    before = by_src.get(src)
    if before is not None and same(before, data):
        return False
    by_src[src] = data
    return True


def note_arrival(arrived_at: dict[int, set[int]], src: int, tick: int) -> None:
    """Note in ``arrived_at`` (senders by tick) that ``src``'s message of ``tick``
    arrived."""
    arrived = arrived_at.get(tick)
    if arrived is None:
        arrived = arrived_at[tick] = set()
    arrived.add(src)


_NONE = frozenset[int]()  # no message of a tick arrived


def count_missing(arrived_at: dict[int, set[int]], expected: Expected) -> int:
    """How many of the ``expected`` messages are not in ``arrived_at``."""
    if len(expected) == 1:  # the ideal network: the messages of one tick
        for seq, srcs in expected.items():
            got = arrived_at.get(seq)
            return len(srcs) if got is None else len(srcs - got)
    return sum(len(srcs - arrived_at.get(seq, _NONE)) for seq, srcs in expected.items())


def freshen(fresh: dict[int, K], heard: K) -> None:
    """``heard`` is its sender's freshest share in ``fresh``, unless one for a later
    tick is there (of the same tick, the one given last)."""
    known = fresh.get(heard.agent)
    if known is None or known.tick <= heard.tick:
        fresh[heard.agent] = heard


def forget_ticks(before: int, *books: dict[int, Any]) -> None:
    """Drop the entries of the ticks before ``before`` from each of ``books``."""
    for book in books:
        for tick in [t for t in book if t < before]:
            del book[tick]
