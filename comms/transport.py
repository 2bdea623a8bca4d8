"""The transport interface, and the subscription queue that bridges callbacks to asyncio.

A transport publishes bytes on keys, delivers what matches a key expression into a
bounded :class:`Subscription` (drops counted, never blocking the sender's thread), and
offers liveliness tokens for membership. :mod:`comms.zenoh_transport` implements it
over Zenoh, :mod:`comms.memory` in memory for fast tests.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import time
from collections import deque
from collections.abc import Callable
from typing import Protocol

DEFAULT_QUEUE = 4096

#: How long the reader of a :class:`Pulled` subscription that waits sleeps before it looks
#: again: first, and at most (doubling in between).
PULL_FIRST_S, PULL_MOST_S = 1e-4, 2e-3


class Delivery:
    """One received sample: its key, its payload, for token watches whether alive, and
    when it was received (``time.monotonic()``, the event loop's clock). Made on a
    transport's receiving thread for every sample, and never changed after (a plain class
    with slots: a third of a frozen dataclass's cost to make).

    ``shared``: the same payload object is delivered to other receivers in this process
    too (the in-memory transport's publications), so that the message decoded by the
    first serves them all (:func:`comms.codec.decode`'s ``keep``)."""

    __slots__ = ("alive", "at", "key", "payload", "shared")

    def __init__(self, key: str, payload: bytes = b"", alive: bool = True,
                 shared: bool = False) -> None:
        self.key, self.payload, self.alive, self.shared = key, payload, alive, shared
        self.at = time.monotonic()

    def __repr__(self) -> str:
        return (f"Delivery(key={self.key!r}, payload=<{len(self.payload)} bytes>, "
                f"alive={self.alive}, at={self.at})")


#: What :meth:`Subscription.get` returns after :meth:`Subscription.wake`: no sample, a cue
#: for the reader to look again at what it waits for.
WAKE = Delivery(key="")


class Subscription:
    """A bounded queue of deliveries, fed from any thread.

    The feeding side (a Zenoh callback thread) appends and returns; it wakes the event
    loop only when a reader waits (:meth:`get`, :meth:`wait`). Deliveries that come while
    their reader is busy cost no wake-up: a reader that takes them when it needs them
    (:meth:`take`) reads a tick's worth of messages on one. A full queue drops the delivery
    and counts it (``dropped``, counted on the feeding thread: Zenoh's runtime runs on one,
    see :mod:`comms.zenoh_transport`).
    """

    def __init__(self, loop: asyncio.AbstractEventLoop, maxsize: int = DEFAULT_QUEUE) -> None:
        self._loop = loop
        self._items: deque[Delivery] = deque()
        self._maxsize = maxsize
        self._waiter: asyncio.Future[None] | None = None  # the reader's, while it waits
        self._armed = False  # a reader waits: the delivery that makes _want wakes it
        self._want = 1
        self._taken = 0  # deliveries taken by the reader
        self._wakes = 0  # wakes waiting
        self.dropped = 0
        self.closed = False

    @property
    def received(self) -> int:
        """Deliveries accepted so far (taken or waiting)."""
        return self._taken + len(self._items) - self._wakes

    def push_threadsafe(self, item: Delivery) -> None:
        """Hand ``item`` over from any thread (a no-op once closed)."""
        if self._append(item):
            with contextlib.suppress(RuntimeError):  # the loop is closing
                self._loop.call_soon_threadsafe(self._wake_reader)

    def push(self, item: Delivery) -> None:
        """Hand ``item`` over from the event loop's thread."""
        if self._append(item):
            self._wake_reader()

    def _wake_reader(self) -> None:
        """Wake the reader if it waits (on the event loop's thread; a reader woken for
        nothing looks again and waits on)."""
        waiter = self._waiter
        if waiter is not None and not waiter.done():
            waiter.set_result(None)

    def _append(self, item: Delivery) -> bool:
        """Queue ``item`` (or count a drop); whether the waiting reader is to be woken."""
        if self.closed:
            return False
        if len(self._items) >= self._maxsize:
            self.dropped += 1
            return False
        self._items.append(item)
        if self._armed and len(self._items) >= self._want:
            self._armed = False
            return True
        return False

    def wake(self) -> None:
        """Wake the reader: its next :meth:`get` returns :data:`WAKE` (not counted)."""
        if not self.closed:
            self._items.append(WAKE)  # past the bound: a wake is never dropped
            self._wakes += 1
            self._armed = False
            self._wake_reader()

    async def wait(self, at_least: int = 1) -> None:
        """Return once ``at_least`` deliveries are waiting, or a :meth:`wake`: a reader that
        needs several (a lock-step tick's actions) is woken once for all of them."""
        while len(self._items) < at_least and not self._wakes:
            self._want = at_least
            self._armed = True  # armed before looking again: a delivery in between is seen
            if len(self._items) >= at_least:
                break
            await self._sleep()
        self._armed = False

    async def _sleep(self, timeout_s: float | None = None) -> None:
        """Wait for :meth:`_wake_reader` (a future of its own, not an :class:`asyncio.Event`:
        a wait a tick, the cheaper), or ``timeout_s``."""
        self._waiter = waiter = self._loop.create_future()
        timer = None if timeout_s is None else self._loop.call_later(timeout_s,
                                                                     self._wake_reader)
        try:
            await waiter
        finally:
            self._waiter = None
            if timer is not None:
                timer.cancel()

    async def get(self) -> Delivery:
        """The next delivery (or :data:`WAKE`)."""
        if not self._items:
            await self.wait()
        return self._take_one()

    def get_nowait(self) -> Delivery | None:
        """The next delivery if one is waiting."""
        return self._take_one() if self._items else None

    def take(self) -> list[Delivery]:
        """Every delivery waiting, in order of arrival."""
        out = list(self._items)
        self._items.clear()
        wakes = out.count(WAKE) if self._wakes else 0  # by identity: WAKE is one object
        self._wakes -= wakes
        self._taken += len(out) - wakes
        return out

    def _take_one(self) -> Delivery:
        item = self._items.popleft()
        if item is WAKE:
            self._wakes -= 1
        else:
            self._taken += 1
        return item

    def pending(self) -> int:
        """Deliveries waiting."""
        return len(self._items)

    def __aiter__(self) -> Subscription:
        return self

    async def __anext__(self) -> Delivery:
        """The next delivery, for ``async for``: a subscription never ends."""
        return await self.get()


class Pulled(Subscription):
    """A subscription whose samples wait in the transport until read (``fetch`` gives
    those come since it last did): no thread hands each one over, so a sample costs no
    interpreter hand-off and no wake-up. A reader that waits looks again after
    :data:`PULL_FIRST_S`, twice as long each time up to :data:`PULL_MOST_S`, or at once at
    a :meth:`wake`. What the transport could not hold meanwhile it dropped, the oldest
    first (uncounted: ``dropped`` counts only what this queue refused)."""

    def __init__(self, loop: asyncio.AbstractEventLoop, fetch: Callable[[], list[Delivery]],
                 maxsize: int = DEFAULT_QUEUE) -> None:
        super().__init__(loop, maxsize)
        self._fetch = fetch

    def _pull(self) -> None:
        for d in self._fetch():
            self._append(d)

    async def wait(self, at_least: int = 1) -> None:
        pause = PULL_FIRST_S
        while True:
            self._pull()
            if len(self._items) >= at_least or self._wakes:
                return
            await self._sleep(pause)  # or woken by a wake
            pause = min(2 * pause, PULL_MOST_S)

    def get_nowait(self) -> Delivery | None:
        self._pull()
        return super().get_nowait()

    def take(self) -> list[Delivery]:
        self._pull()
        return super().take()

    def pending(self) -> int:
        self._pull()
        return super().pending()

    @property
    def received(self) -> int:
        self._pull()
        return super().received


class Token(Protocol):
    """A liveliness token; closing it withdraws it."""

    def close(self) -> None: ...


class Transport(Protocol):
    """What the world and the agents need from a network."""

    published: int
    published_bytes: int

    def publish(self, key: str, payload: bytes, remote_only: bool = False) -> None:
        """Send ``payload`` on ``key``; with ``remote_only``, not to this transport's own
        subscriptions (a process that hears itself wastes a wake-up per message)."""

    def advertise(self, key: str, remote_only: bool = False) -> None:
        """Make ready to publish on ``key`` (a process's first publication on a key costs
        it a declaration, which a real-time tick had better not wait for)."""

    def subscribe(self, *key_exprs: str, maxsize: int = DEFAULT_QUEUE, pulled: bool = False
                  ) -> Subscription:
        """Deliver every payload published on a key matching any of ``key_exprs`` (non
        overlapping) to one queue; ``pulled``: one that the reader pulls (:class:`Pulled`),
        where the transport hands samples over on a thread of its own."""

    def declare_token(self, key: str) -> Token:
        """Announce a liveliness token on ``key``."""

    async def present_tokens(self, key_expr: str, timeout_s: float = 1.0) -> list[str]:
        """The keys of the tokens on ``key_expr`` present now."""

    def watch_tokens(self, key_expr: str, maxsize: int = DEFAULT_QUEUE) -> Subscription:
        """Deliver token appearances (``alive``) and disappearances, the present ones first."""

    def close(self) -> None:
        """Undeclare everything and leave the network."""


def process_cpu_s() -> float:
    """CPU seconds this process has used so far, all its threads, user and system."""
    t = os.times()
    return t.user + t.system


def _status_mib(field: str) -> float | None:
    """A ``kB`` field of ``/proc/self/status`` in MiB, or None where it cannot be read."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith(f"{field}:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return None


def rss_mib() -> float:
    """This process's resident memory now, in MiB (0 where ``/proc`` is not there)."""
    return _status_mib("VmRSS") or 0.0


def peak_rss_mib() -> float:
    """This process's peak resident memory, in MiB (for the benchmarks).

    Read from ``VmHWM``: unlike ``ru_maxrss``, it is not inherited from the parent
    across ``execve``.
    """
    peak = _status_mib("VmHWM")
    if peak is not None:
        return peak
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
