"""The subscription queue: fed from another thread, it wakes the event loop only when a
reader waits, and never loses a delivery between a reader's look and its wait."""

from __future__ import annotations

import asyncio
import sys
import threading
import time

from comms.transport import WAKE, Delivery, Subscription


class _CountingLoop:
    """Counts the callbacks other threads schedule on the running loop."""

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self.loop, self.scheduled = loop, 0

    def call_soon_threadsafe(self, *args: object) -> object:
        self.scheduled += 1
        return self.loop.call_soon_threadsafe(*args)  # type: ignore[arg-type]

    def create_future(self) -> asyncio.Future[None]:
        return self.loop.create_future()


def _push(sub: Subscription, n: int) -> None:
    for i in range(n):
        sub.push_threadsafe(Delivery("k", bytes([i % 256])))


def _feed(sub: Subscription, n: int) -> None:
    """Push ``n`` deliveries from another thread, and wait for it."""
    thread = threading.Thread(target=_push, args=(sub, n))
    thread.start()
    thread.join()


async def test_deliveries_to_a_busy_reader_schedule_nothing() -> None:
    counting = _CountingLoop(asyncio.get_running_loop())
    sub = Subscription(counting, maxsize=100)  # type: ignore[arg-type]
    _feed(sub, 30)
    assert counting.scheduled == 0
    assert sub.received == 30 and sub.pending() == 30
    assert [d.payload for d in sub.take()] == [bytes([i]) for i in range(30)]
    assert sub.take() == [] and sub.received == 30


async def test_a_waiting_reader_is_woken_once_per_wait() -> None:
    counting = _CountingLoop(asyncio.get_running_loop())
    sub = Subscription(counting, maxsize=100)  # type: ignore[arg-type]
    for round_ in range(20):
        reader = asyncio.ensure_future(sub.get())
        await asyncio.sleep(0)  # the reader waits now
        _feed(sub, 3)
        first = await asyncio.wait_for(reader, 5.0)
        assert first.payload == b"\x00"
        assert [d.payload for d in sub.take()] == [b"\x01", b"\x02"]
        assert counting.scheduled == round_ + 1  # one wake-up for three deliveries


def _push_one_by_one(sub: Subscription, n: int) -> None:
    """Push each delivery once the reader has taken the one before: each could be the last."""
    for i in range(n):
        give_up = time.monotonic() + 5.0  # the reader stopped reading: the test has failed
        while sub.pending():
            if time.monotonic() > give_up:
                return
            time.sleep(0)
        sub.push_threadsafe(Delivery("k", bytes([i % 256])))


async def test_a_reader_never_misses_its_wake_up() -> None:
    """A feeding thread races the reader's looks and waits, each delivery possibly the
    last: every one is read, none left waiting."""
    sub = Subscription(asyncio.get_running_loop(), maxsize=100_000)
    n = 5_000
    got = 0
    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # the threads take turns between almost every bytecode
    try:
        feeder = threading.Thread(target=_push_one_by_one, args=(sub, n))
        feeder.start()
        while got < n:
            await asyncio.wait_for(sub.wait(), 2.0)  # a lost wake-up would time out here
            got += len(sub.take())
        feeder.join()
    finally:
        sys.setswitchinterval(interval)
    assert got == n and sub.dropped == 0


async def test_a_full_queue_drops_but_a_wake_always_gets_through() -> None:
    sub = Subscription(asyncio.get_running_loop(), maxsize=2)
    _feed(sub, 5)
    sub.wake()
    assert sub.dropped == 3 and sub.received == 2
    assert [d.payload for d in sub.take()] == [b"\x00", b"\x01", b""]
    sub.wake()
    assert await asyncio.wait_for(sub.get(), 1.0) is WAKE
    assert sub.received == 2  # wakes are not deliveries


async def test_a_reader_waiting_for_several_is_woken_once_they_are_all_in() -> None:
    counting = _CountingLoop(asyncio.get_running_loop())
    sub = Subscription(counting, maxsize=100)  # type: ignore[arg-type]
    waiter = asyncio.ensure_future(sub.wait(4))
    await asyncio.sleep(0)
    _feed(sub, 3)
    await asyncio.sleep(0.05)
    assert not waiter.done() and counting.scheduled == 0
    _feed(sub, 1)
    await asyncio.wait_for(waiter, 5.0)
    assert counting.scheduled == 1 and len(sub.take()) == 4
    waiter = asyncio.ensure_future(sub.wait(4))  # a wake ends the wait short of four
    await asyncio.sleep(0)
    sub.wake()
    await asyncio.wait_for(waiter, 5.0)
    assert sub.take() == [WAKE]
