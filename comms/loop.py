"""The event loop every decoynet process runs on: uvloop, or asyncio's own.

Each message a process receives crosses from a Zenoh thread into the event loop. uvloop's
cross-thread wake-up and its loop are cheaper than the standard loop's (a lock-step run of
the null scenario ticks about 15 % faster on it here), but its clock and timers move in
whole milliseconds, which would cost a real-time world its sub-millisecond tick accuracy.
So every process runs on uvloop where it is installed, except the world of a real-time run
(and a run in one process in real time), which keeps asyncio's finer clock. One
environment variable, ``DECOYNET_EVENT_LOOP`` (``asyncio`` or ``uvloop``), set by
``decoynet --event-loop`` and inherited by every child process a launcher starts, puts
every process on the loop it names instead.
"""

from __future__ import annotations

import asyncio
import importlib.util
import os
from collections.abc import Callable, Coroutine
from typing import Any, Literal, TypeVar, get_args

from comms.errors import UsageError

EventLoop = Literal["asyncio", "uvloop"]
ENV = "DECOYNET_EVENT_LOOP"
T = TypeVar("T")


def available() -> tuple[EventLoop, ...]:
    """The event loops this machine can run."""
    if importlib.util.find_spec("uvloop") is not None:
        return ("asyncio", "uvloop")
    return ("asyncio",)


def chosen(paces_real_time: bool = False) -> EventLoop:
    """The loop named by ``DECOYNET_EVENT_LOOP``; else uvloop where installed, but
    asyncio's for a process that paces real-time ticks (``paces_real_time``)."""
    name = os.environ.get(ENV, "")
    if not name:
        return "asyncio" if paces_real_time else available()[-1]
    if name not in get_args(EventLoop):
        raise UsageError(f"{ENV}={name!r}: expected one of {', '.join(get_args(EventLoop))}")
    if name not in available():
        raise UsageError(f"{ENV}={name!r}, but uvloop is not installed (pip install uvloop)")
    return name


def choose(name: EventLoop) -> None:
    """Use ``name`` in this process and in every process it starts from now on."""
    os.environ[ENV] = name
    chosen()  # fail now, not in a child


def _factory(name: EventLoop) -> Callable[[], asyncio.AbstractEventLoop]:
    if name == "uvloop":
        import uvloop

        return uvloop.new_event_loop
    return asyncio.new_event_loop


def run(main: Coroutine[Any, Any, T], loop: EventLoop | None = None) -> T:
    """``asyncio.run(main)`` on ``loop``, by default the chosen one."""
    with asyncio.Runner(loop_factory=_factory(loop or chosen())) as runner:
        return runner.run(main)
