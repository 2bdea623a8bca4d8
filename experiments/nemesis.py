"""Faults that strike a live run from outside it: a garbage client that floods every key
it hears.

The flood is what an outsider on an open run's endpoint can do: connect as a Zenoh client,
listen to everything, and every ``period_s`` send on each key it has heard random bytes, a
truncated copy of what it heard there, msgpack of the wrong type, a copy whose numbers are
all NaN or infinite, and an oversized payload. A run must come out of it unchanged, the
garbage counted under ``rejected`` (the oversized payloads dropped by Zenoh before Python).
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import random
import time
from dataclasses import dataclass, field
from typing import Any

import msgpack

from comms.codec import MAX_PAYLOAD_BYTES
from comms.session import SessionConfig
from comms.zenoh_transport import ZenohTransport

#: The size of the flood's oversized payloads: twice what any session accepts.
OVERSIZED_BYTES = 2 * MAX_PAYLOAD_BYTES


@dataclass
class FloodReport:
    """What a flood sent."""

    sent: int = 0
    sent_bytes: int = 0
    keys: set[str] = field(default_factory=set)


def _poisoned(value: Any, bad: float) -> Any:
    """``value`` with every float ``bad`` and every byte string (an array's data) filled
    with ``0xff`` bytes (NaN as any float dtype)."""
    if isinstance(value, dict):
        return {k: _poisoned(v, bad) for k, v in value.items()}
    if isinstance(value, list):
        return [_poisoned(v, bad) for v in value]
    if isinstance(value, float):
        return bad
    if isinstance(value, bytes):
        return b"\xff" * len(value)
    return value


def garbage(heard: bytes, rng: random.Random) -> list[bytes]:
    """What the flood sends on a key where it heard ``heard``."""
    try:
        decoded = msgpack.unpackb(heard, raw=False)
    except Exception:  # msgpack raises several unrelated types; it was garbage already
        decoded = {}
    poisoned = [msgpack.packb(changed, use_bin_type=True) for changed in
                (_poisoned(decoded, bad) for bad in (math.nan, math.inf)) if changed != decoded]
    return [
        rng.randbytes(rng.randint(0, 300)),
        heard[: rng.randint(0, max(0, len(heard) - 1))],
        msgpack.packb([1, "two", None, 3.0]),
        # A message without a float or an array is not poisoned: its copy would be a
        # replay of a valid message, no garbage (a secured run refuses replays' senders).
        *poisoned,
        bytes(OVERSIZED_BYTES),
    ]


async def flood(endpoint: str, until: asyncio.Event, period_s: float = 0.01, seed: int = 0,
                session: SessionConfig | None = None, on: asyncio.Event | None = None
                ) -> FloodReport:
    """Flood the run behind ``endpoint`` (as a Zenoh client) until ``until`` is set; with
    ``on``, one client that floods in bursts, only while ``on`` is set (it listens all the
    while).

    Raises:
        TransportError: the endpoint refused the client (a secured run does).
    """
    rng = random.Random(seed)
    report = FloodReport()
    cfg = session or SessionConfig(mode="client", connect=(endpoint,))
    async with ZenohTransport.open(cfg) as t:
        heard = t.subscribe("**")
        last: dict[str, bytes] = {}
        while not until.is_set():
            started = time.monotonic()
            for d in heard.take():
                if d.key:
                    last[d.key] = d.payload
            quiet = on is not None and not on.is_set()
            for key, payload in [] if quiet else list(last.items()):
                for junk in garbage(payload, rng):
                    t.publish(key, junk)
                    report.sent += 1
                    report.sent_bytes += len(junk)
            report.keys.update(last)
            left = period_s - (time.monotonic() - started)
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(until.wait(), max(left, 0.0))
    return report


__all__ = ["OVERSIZED_BYTES", "FloodReport", "flood", "garbage"]
