"""Child processes of the messaging benchmarks, on the same callback-to-asyncio bridge as
the decoy processes.

``python -m experiments.echo rtt ENDPOINT PREFIX`` answers every payload on
``PREFIX/ping`` with the same payload on ``PREFIX/pong``, and exits on an empty payload.

``python -m experiments.echo tick ENDPOINT PREFIX I N MESSAGE_BYTES`` is decoy I of N in
a lock-step tick with no work in it, laid out as a run: a client of the world's router
at ENDPOINT, it answers each payload on ``PREFIX/obs/I`` with one message of
``MESSAGE_BYTES`` (its action and its share, as a decoy sends) on ``PREFIX/action/I``, to
which the world and every other decoy subscribe. On an empty observation it reports, on
``PREFIX/done/I``, the CPU seconds it used and the messages of the others it heard, then
exits.
"""

from __future__ import annotations

import asyncio
import sys

import msgpack

from comms import loop as event_loop
from comms.session import SessionConfig
from comms.transport import process_cpu_s
from comms.zenoh_transport import ZenohTransport


async def echo(endpoint: str, prefix: str) -> None:
    """Serve pings until an empty one arrives."""
    async with ZenohTransport.open(SessionConfig(connect=(endpoint,))) as t:
        pings = t.subscribe(f"{prefix}/ping")
        token = t.declare_token(f"{prefix}/ready")
        async for d in pings:
            t.publish(f"{prefix}/pong", d.payload)
            if not d.payload:
                break
        token.close()


async def tick_agent(endpoint: str, prefix: str, i: int, n: int, message_bytes: int) -> None:
    """Decoy ``i`` of the no-work lock-step tick: it takes in the others' messages at each
    of its ticks, as a decoy process does."""
    session = SessionConfig(mode="client", connect=(endpoint,))
    async with ZenohTransport.open(session) as t:
        obs = t.subscribe(f"{prefix}/obs/{i}")
        peers = t.subscribe(*(f"{prefix}/action/{j}" for j in range(n) if j != i))
        token = t.declare_token(f"{prefix}/ready/{i}")
        message = b"a" * message_bytes
        cpu0, ticks = 0.0, 0
        async for d in obs:
            if ticks == 0:
                cpu0 = process_cpu_s()
            if not d.payload:
                break
            ticks += 1
            peers.take()
            t.publish(f"{prefix}/action/{i}", message, remote_only=True)
        cpu = process_cpu_s() - cpu0
        # The others' last states may still be on their way: wait for them (a little).
        for _ in range(200):
            peers.take()
            if peers.received >= (n - 1) * ticks:
                break
            await asyncio.sleep(0.01)
        t.publish(f"{prefix}/done/{i}", msgpack.packb({"cpu_s": cpu, "heard": peers.received}))
        token.close()
        await asyncio.sleep(0.2)  # let the report leave before the session closes


if __name__ == "__main__":
    if sys.argv[1] == "rtt":
        event_loop.run(echo(sys.argv[2], sys.argv[3]))
    else:
        event_loop.run(tick_agent(sys.argv[2], sys.argv[3], *map(int, sys.argv[4:7])))
