"""Garbage on every key of a live run over Zenoh is counted and dropped; results unchanged."""

from __future__ import annotations

import asyncio
import math
import random
from contextlib import AsyncExitStack
from pathlib import Path
from typing import Any

import msgpack
import numpy as np
from msgspec.structs import replace

from comms.codec import MAX_PAYLOAD_BYTES, encode
from comms.keys import Keys
from comms.messages import SCHEMA_VERSION, Observation, Share
from comms.session import SessionConfig
from comms.zenoh_transport import ZenohTransport
from experiments.config import ExperimentConfig
from experiments.scenarios.honeypot.batch import run_inprocess
from tests.nodes import honeypot_action, run_nodes, zenoh_team


def _garbage(keys: Keys, rng: random.Random) -> list[tuple[str, bytes]]:
    """Random bytes and crafted invalid messages, for every key of the run."""
    v2 = {"dtype": "<f8", "shape": [2], "data": np.zeros(2).tobytes()}
    tag: dict[str, Any] = {"schema_name": "honeypot", "schema_version": 1, "episode": 0,
                           "tick": 1}
    own = {"ft": np.zeros(2), "heading": 9, "attacker": np.ones(2), "gamma": 0.0, "los": 0.0}
    obs = Observation(**tag, agent=1, data={**own, "ship": np.zeros(2),
                                            "honeypot": np.zeros(2)})
    state = Share(**tag, agent=2, data={**own, "position": np.zeros(2)})
    wire = msgpack.unpackb(encode(obs))
    crafted = [
        msgpack.packb({"kind": "obs", "v": SCHEMA_VERSION}),  # missing fields
        msgpack.packb({**wire, "data": {**wire["data"], "gamma": math.nan}}),  # NaN
        msgpack.packb({**wire, "data": {**wire["data"], "ft": {**v2, "data": np.array(
            [math.inf, 0.0]).tobytes()}}}),  # infinity in an array
        msgpack.packb({**wire, "tick": -5}),  # out of range
        msgpack.packb({"kind": "action", "v": SCHEMA_VERSION, **tag, "tick": 3, "agent": 99_999,
                       "data": {"heading": 3}}),  # unknown agent id
        msgpack.packb({**wire, "v": 7}),  # unknown version
        msgpack.packb({"kind": "teleport", "v": SCHEMA_VERSION}),  # unknown kind
        b"\x00" * (MAX_PAYLOAD_BYTES + 10),  # oversized
        # Well-formed messages whose payload the scenario refuses.
        encode(replace(obs, schema_name="another")),
        encode(replace(obs, data={**obs.data, "heading": 400})),
        encode(replace(state, data={"ft": np.zeros(2)})),
        encode(honeypot_action(0, 2, 1, 999)),
        # What it acted on, impossible: a peer the run lacks, a share from its future.
        encode(replace(honeypot_action(0, 2, 1, 3), heard=((7, 1, False),))),
        encode(replace(honeypot_action(0, 2, 1, 3), heard=((2, 9, True),))),
    ]
    n = 4
    every_key = [keys.info, keys.control, *(keys.obs(i) for i in range(n)),
                 *(keys.state(i) for i in range(n)), *(keys.action(i) for i in range(n)),
                 *(keys.link_report(i) for i in range(n))]
    out = []
    for key in every_key:
        out += [(key, rng.randbytes(rng.randint(0, 200))) for _ in range(3)]
        out += [(key, c) for c in crafted]
    # Valid messages on the wrong key.
    out += [(keys.action(1), encode(state)),  # a state where an action belongs
            (keys.state(1), encode(state)),  # decoy 2's state on decoy 1's key
            (keys.obs(2), encode(obs)),  # decoy 1's observation on decoy 2's key
            (keys.action(1), encode(honeypot_action(0, 2, 2, 0)))]
    return out


async def test_garbage_everywhere_changes_nothing(tmp_path: Path, free_endpoint: str,
                                                  run_id: str) -> None:
    cfg = ExperimentConfig.model_validate({"seed": 9, "world": {"max_time_s": 8.0}})
    keys = Keys(run_id)
    rng = random.Random(0)
    async with AsyncExitStack() as stack:
        world_t, agents = await zenoh_team(stack, free_endpoint)
        rogue = await stack.enter_async_context(
            ZenohTransport.open(SessionConfig(connect=(free_endpoint,))))
        junk = _garbage(keys, rng)
        under_way = rogue.subscribe(keys.obs(0))
        over = asyncio.Event()

        async def attack() -> int:
            """Rounds of garbage on every key, from the run's first observation on (a
            round's first message arrives long before the last tick) until its end."""
            await under_way.get()
            rounds = 0
            while rounds < 5 and not over.is_set():
                for key, payload in junk:
                    rogue.publish(key, payload)
                rounds += 1
                await asyncio.sleep(0.05)
            return rounds

        attacker = asyncio.ensure_future(attack())
        report, trace = await run_nodes(cfg, run_id, world_t, agents, [[0], [1], [2], [3]],
                                        tmp_path)
        over.set()
        assert await attacker >= 1  # rounds of garbage on every key
    assert report.complete
    clean = run_inprocess(cfg.world, cfg.learner, [9])
    for name in ("ft", "attacker", "heading", "reward", "end_tick"):
        assert np.array_equal(getattr(trace, name), getattr(clean, name), equal_nan=True)
    world = report.rejected
    for reason in ("msgpack", "schema", "kind", "version", "wrong_kind", "wrong_key"):
        assert world[reason] > 0, reason
    # Oversized payloads are dropped by Zenoh at the world's session, before Python.
    assert world["oversized"] == 0 and report.rejected_by_agents["oversized"] == 0
    assert world["bad_payload"] > 0 and world["bad_heard"] > 0
    decoys = report.rejected_by_agents
    for reason in ("msgpack", "schema", "wrong_key", "wrong_schema", "bad_payload"):
        assert decoys[reason] > 0, reason
