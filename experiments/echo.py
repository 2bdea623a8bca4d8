"""An echo process for the round-trip benchmark: ``python -m experiments.echo ENDPOINT PREFIX``.

It answers every payload on ``PREFIX/ping`` with the same payload on ``PREFIX/pong``,
through the same callback-to-asyncio bridge as the decoy processes, and exits on an empty
payload.
"""

from __future__ import annotations

import asyncio
import sys

from comms.session import SessionConfig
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


if __name__ == "__main__":
    asyncio.run(echo(sys.argv[1], sys.argv[2]))
