"""The decoy process: bad assignments and a world that disappears are clear errors;
checkpoints give back what was saved, and a damaged one is an error that says so."""

from __future__ import annotations

import asyncio
from pathlib import Path

import msgpack
import numpy as np
import pytest

from agents.node import AgentProcess, BadAssignment, WorldGone, read_checkpoint, write_checkpoint
from comms.codec import encode
from comms.keys import Keys
from comms.memory import MemoryHub, MemoryTransport
from comms.messages import Info
from comms.payload import same
from experiments.processes import make_agent
from experiments.scenarios.honeypot.world_params import WorldParams


def _info(run: str, n: int = 4) -> bytes:
    return encode(Info(run=run, scenario="honeypot", schema_name="honeypot", schema_version=1,
                       n_agents=n, episodes=1, seed=0,
                       world=WorldParams(n_agents=n).model_dump(mode="json"), learner={}))


async def test_an_id_the_run_lacks_is_refused(run_id: str) -> None:
    hub = MemoryHub()
    world = MemoryTransport(hub)
    proc = AgentProcess(MemoryTransport(hub), run_id, [7], make_agent)
    task = asyncio.ensure_future(proc.serve())
    await asyncio.sleep(0.01)
    world.publish(Keys(run_id).info, _info(run_id))
    with pytest.raises(ExceptionGroup) as exc:
        await asyncio.wait_for(task, 5)
    assert exc.group_contains(BadAssignment, match=r"agents \[7\] requested, but the run has 4")


async def test_world_leaving_mid_run_stops_the_decoy(run_id: str) -> None:
    hub = MemoryHub()
    world = MemoryTransport(hub)
    token = world.declare_token(Keys(run_id).alive_world)
    proc = AgentProcess(MemoryTransport(hub), run_id, [0], make_agent)
    task = asyncio.ensure_future(proc.serve())
    await asyncio.sleep(0.01)
    world.publish(Keys(run_id).info, _info(run_id))
    await asyncio.sleep(0.01)
    token.close()
    with pytest.raises(ExceptionGroup) as exc:
        await asyncio.wait_for(task, 5)
    assert exc.group_contains(WorldGone)
    # The decoy withdrew its tokens on the way out.
    assert not any(k.startswith(Keys(run_id).root + "/alive/agent") for k in hub.tokens)


def test_a_process_needs_a_decoy() -> None:
    with pytest.raises(BadAssignment):
        AgentProcess(MemoryTransport(MemoryHub()), "r", [], make_agent)


def test_a_checkpoint_gives_back_what_was_saved(tmp_path: Path) -> None:
    state = {"t": 41, "regret": np.linspace(-1.0, 1.0, 36).reshape(1, 1, 36),
             "last": 3, "rate": 0.25}
    path = tmp_path / "agent-0.ckpt"
    write_checkpoint(path, state, "run-a", 2, 40)
    run, episode, tick, back = read_checkpoint(path)
    assert (run, episode, tick) == ("run-a", 2, 40)
    assert back.keys() == state.keys() and same(back, {**state})


@pytest.mark.parametrize("content", [b"", b"\x00\x01garbage", msgpack.packb([1, 2]),
                                     msgpack.packb({"run": "r", "episode": 0}),
                                     msgpack.packb({"run": 1, "episode": 0, "tick": 0,
                                                    "state": {}}),
                                     msgpack.packb({"run": "r", "episode": 0, "tick": 0,
                                                    "state": {"x": {"dtype": "<f8"}}})])
def test_a_damaged_checkpoint_is_a_value_error(tmp_path: Path, content: bytes) -> None:
    path = tmp_path / "agent-0.ckpt"
    path.write_bytes(content)
    with pytest.raises(ValueError, match="not a checkpoint"):
        read_checkpoint(path)
