"""``decoynet watch``: a live view of a run, from any machine that reaches its endpoint."""

from __future__ import annotations

import asyncio
import itertools
import math
import sys

import numpy as np

from comms.codec import decode
from comms.errors import MalformedMessage
from comms.keys import PREFIX
from comms.messages import Observation, Shutdown
from comms.session import SessionConfig
from comms.zenoh_transport import ZenohTransport
from world.geometry import line_miss, unit


def status_line(run: str, latest: dict[int, Observation]) -> str:
    """One line: tick, miss distance per decoy, FT separation, distance to the honeypot."""
    obs = [latest[i] for i in sorted(latest)]
    tick = max(o.tick for o in obs)
    miss = [float(line_miss(o.ship, o.attacker, unit(np.array(o.gamma)))) for o in obs]
    sep = max((math.dist(a.ft, b.ft) for a, b in itertools.combinations(obs, 2)), default=0.0)
    hp = [math.dist(o.ft, o.honeypot) for o in obs]
    return (f"{run} ep {obs[0].episode} tick {tick:5d} | miss " +
            " ".join(f"{d:7.1f}" for d in miss) + f" m | separation {sep:6.1f} m | honeypot " +
            " ".join(f"{d:6.1f}" for d in hp) + " m")


async def watch(endpoint: str, run: str, every_s: float, duration_s: float | None) -> int:
    """Print a status line every ``every_s`` seconds until the run shuts down."""
    session = SessionConfig(mode="client", connect=(endpoint,))
    async with ZenohTransport.open(session) as t:
        obs_sub = t.subscribe(f"{PREFIX}/{run}/world/**")
        latest: dict[tuple[str, int], Observation] = {}
        loop = asyncio.get_running_loop()
        stop_at = None if duration_s is None else loop.time() + duration_s
        next_print = loop.time() + every_s
        print(f"watching {endpoint} (run {run})", file=sys.stderr)
        while stop_at is None or loop.time() < stop_at:
            try:
                async with asyncio.timeout_at(next_print):
                    d = await obs_sub.get()
                    try:
                        msg = decode(d.payload, d.key)
                    except MalformedMessage:
                        continue
                    run_id = d.key.split("/")[2]
                    if isinstance(msg, Observation):
                        latest[(run_id, msg.agent)] = msg
                    elif isinstance(msg, Shutdown):
                        print(f"{run_id}: run over (complete={msg.complete})")
                        return 0
            except TimeoutError:
                next_print = loop.time() + every_s
                for run_id in sorted({r for r, _ in latest}):
                    mine = {i: o for (r, i), o in latest.items() if r == run_id}
                    print(status_line(run_id, mine), flush=True)
    return 0
