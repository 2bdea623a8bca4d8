"""What the agents hosted in one process hear in one episode over the ideal network.

On the paper's network (complete, instant, lossless) and without relaying, every share
reaches every agent of the run but its sender, as sent. The agents one process hosts then
hear exactly the same messages: a :class:`Board` keeps them once for all of them, and
each agent reads it through its :class:`BoardInbox`, which answers as an
:class:`~agents.inbox.Inbox` of its own would (its peers' freshest shares for a tick no
later than its own, the messages it expects, its counts). A share is taken in once, not
once per agent hosted; the freshest shares of a tick are found once for all the agents at
that tick. 64 decoys in 4 processes filed 1008 shares a tick in each process, 16 copies of
every one.

A share more than two ticks ahead of every agent hosted here is refused (``future_tick``)
for all of them.
"""

from __future__ import annotations

from collections.abc import Sequence

from agents.inbox import (
    Expected,
    LinkCount,
    count_missing,
    forget_ticks,
    freshen,
    note_arrival,
    seen_first,
)
from agents.protocol import Heard
from comms.messages import Relayed, Share
from comms.payload import Payload

#: Each entry of :meth:`BoardInbox.used`: the peer, the tick of its share, whether it was
#: said ahead.
Used = tuple[int, int, bool]


class Board:
    """The shares heard in one episode by the agents ``hosted`` in a process, of a run of
    ``n`` agents over the ideal network."""

    def __init__(self, n: int, hosted: Sequence[int]) -> None:
        self.n = n
        self.views = {i: BoardInbox(self, i) for i in hosted}
        # Per sender, its freshest share for a tick no later than every hosted agent's
        # (``settled``), and the shares kept for later ticks, in the order kept.
        self.settled = -1
        self.fresh: dict[int, Share] = {}
        self.recent: list[Share] = []
        # By tick, the senders whose messages arrived and the data of each one's last.
        self.arrived_at: dict[int, set[int]] = {}
        self.seen: dict[int, dict[int, Payload]] = {}
        # Messages taken in per sender, and of them those for a tick past ``settled``.
        self.total: dict[int, int] = {}
        self.later: dict[int, dict[int, int]] = {}
        # By tick, each sender's freshest share with what an agent's call and its action
        # take of it (until a share for that tick or an earlier one is kept).
        self._latest: dict[int, tuple[list[tuple[int, Share]], dict[int, Heard],
                                      tuple[Used, ...]]] = {}

    def ahead_of_all(self, tick: int) -> bool:
        """Whether a share for ``tick`` is more than two ticks ahead of every agent here."""
        return all(tick > v.tick + 2 for v in self.views.values())

    def arrive(self, msg: Share) -> bool:
        """Take in a share (of a peer, or of an agent hosted here for the others); False
        for one sent again (the same data for the same tick: the network saw it once)."""
        src, tick = msg.agent, msg.tick
        if not seen_first(self.seen, src, tick, msg.data):
            return False
        self.total[src] = self.total.get(src, 0) + 1
        note_arrival(self.arrived_at, src, tick)
        if tick > self.settled:
            later = self.later.get(tick)
            if later is None:
                later = self.later[tick] = {}
            later[src] = later.get(src, 0) + 1
            self.recent.append(msg)
        else:
            freshen(self.fresh, msg)
        if self._latest:  # a forecast for the next tick leaves this tick's as it is
            for made in [t for t in self._latest if t >= tick]:
                del self._latest[made]
        return True

    def settle(self) -> None:
        """An agent moved on: what every agent here has reached joins the settled shares."""
        settled = min(v.tick for v in self.views.values())
        if settled <= self.settled:
            return
        self.settled = settled
        now = [k for k in self.recent if k.tick <= settled]
        if now:
            self.recent = [k for k in self.recent if k.tick > settled]
            for k in now:  # the freshest wins whatever the order; of a tick, the last
                freshen(self.fresh, k)
        for tick in [t for t in self.later if t <= settled]:
            del self.later[tick]
        for tick in [t for t in self._latest if t < settled]:
            del self._latest[tick]

    def latest(self, tick: int) -> tuple[list[tuple[int, Share]], dict[int, Heard],
                                         tuple[Used, ...]]:
        """Each sender's freshest share for a tick no later than ``tick`` (by sender), as
        heard at ``tick`` and as an action reports it: made once per tick for every agent
        here at that tick, and again only once a share for that tick or an earlier one is
        kept (not for the forecasts the agents send for the next tick as they act)."""
        made = self._latest.get(tick)
        if made is not None:
            return made
        best = dict(self.fresh)
        for k in self.recent:
            if k.tick <= tick:
                freshen(best, k)
        shares = sorted(best.items())
        heard = {j: Heard(k.data, k.tick, tick - k.tick) for j, k in shares}
        used = tuple((j, k.tick, k.said_ahead) for j, k in shares)
        self._latest[tick] = (shares, heard, used)
        return shares, heard, used

    def count(self, src: int, tick: int) -> int:
        """How many of ``src``'s messages are for a tick no later than ``tick`` (a link
        counts a message once its receiver reaches the message's tick)."""
        ahead = sum(c.get(src, 0) for t, c in self.later.items() if t > tick)
        return self.total.get(src, 0) - ahead

    def forget(self, before: int) -> None:
        """Drop the bookkeeping of ticks before ``before`` (each agent's freshest share
        stays; each hosted agent asks in turn, 64 ticks back: a message older than that
        which comes again is taken for new, as by an inbox of its own)."""
        forget_ticks(before, self.arrived_at, self.seen)


class BoardInbox:
    """Agent ``me``'s view of a :class:`Board`: the interface of an
    :class:`~agents.inbox.Inbox` that the agent process uses."""

    def __init__(self, board: Board, me: int) -> None:
        self.board = board
        self.me = me
        self.tick = -1
        self.senders = [j for j in range(board.n) if j != me]
        self.position_field = ""  # a range-limited topology locates agents: never here
        self.own_position: object = None

    def advance(self, tick: int) -> None:
        """Move to ``tick``."""
        self.tick = tick
        self.board.settle()

    def expected(self, tick: int, present: set[int]) -> Expected:
        """The messages due at ``tick``: every present peer's share for it."""
        return {tick: present.intersection(self.senders)}

    def missing(self, tick: int, expected: Expected) -> int:
        """How many expected messages have not arrived."""
        return count_missing(self.board.arrived_at, expected)

    def heard(self, tick: int) -> dict[int, Heard]:
        """Each peer's freshest share for a tick no later than ``tick``, with its age."""
        self._check(tick)
        heard = dict(self.board.latest(tick)[1])
        heard.pop(self.me, None)
        return heard

    def used(self, tick: int) -> tuple[Used, ...]:
        """What :meth:`heard` gives at ``tick``, as a replay needs it (see
        :meth:`~agents.inbox.Inbox.used`)."""
        self._check(tick)
        return tuple(u for u in self.board.latest(tick)[2] if u[0] != self.me)

    def heard_latest(self, tick: int) -> list[tuple[int, Share]]:
        """``(j, share)`` for every peer heard from by ``tick``, in the order of j."""
        self._check(tick)
        return [(j, k) for j, k in self.board.latest(tick)[0] if j != self.me]

    def _check(self, tick: int) -> None:
        if tick < self.tick:
            raise ValueError(f"tick {tick} has passed: the inbox is at tick {self.tick}")

    def relayable(self, tick: int) -> tuple[Relayed, ...]:
        """Nothing: the board serves runs that do not relay."""
        return ()

    def take_events(self, tick: int) -> tuple[tuple[int, int, str, int], ...]:
        """Nothing: the ideal network drops, delays and duplicates nothing."""
        return ()

    def forget(self, before: int) -> None:
        self.board.forget(before)

    @property
    def counts(self) -> dict[int, LinkCount]:
        """This agent's incoming links' counts: every message counted was delivered."""
        out = {}
        for src in self.senders:
            n = self.board.count(src, self.tick)
            if n:
                out[src] = LinkCount(sent=n, delivered=n)
        return out
