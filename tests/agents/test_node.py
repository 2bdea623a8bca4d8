"""The decoy process: bad assignments and a world that disappears are clear errors;
checkpoints give back what was saved, and a damaged one is an error that says so."""

from __future__ import annotations

import asyncio

import pytest

from agents.errors import BadAssignment, WorldGone
from agents.node import AgentProcess
from comms.codec import encode
from comms.keys import Keys
from comms.memory import MemoryHub, MemoryTransport
from comms.messages import Info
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


async def test_agents_waiting_for_shares_are_woken_each_once_theirs_are_in(run_id: str
                                                                            ) -> None:
    """The agents of a process waiting for their peers' shares are each woken when what
    they wait for is in, whatever the order they began to wait in; one that gives up does
    not hold the others, and once no agent waits the messages wait unread."""
    hub = MemoryHub()
    world, keys = MemoryTransport(hub), Keys(run_id)
    proc = AgentProcess(MemoryTransport(hub), run_id, [0, 1, 2], make_agent)
    task = asyncio.ensure_future(proc.serve())
    await asyncio.sleep(0.01)
    world.publish(keys.info, _info(run_id))
    await asyncio.wait_for(proc.set_up.wait(), 5)
    peers = proc._peers
    assert peers is not None
    woken: list[tuple[int, int]] = []

    async def wait_for(k: int) -> None:
        await proc._wait_for_shares(lambda: peers.received >= k)
        woken.append((k, peers.received))

    waits = [asyncio.ensure_future(wait_for(k)) for k in (3, 1, 2)]
    gives_up = asyncio.ensure_future(asyncio.wait_for(proc._wait_for_shares(lambda: False),
                                                      0.05))
    await asyncio.sleep(0.01)
    for _ in range(3):
        world.publish(keys.state(3), b"not a message")  # counted and dropped
        await asyncio.sleep(0.02)
    await asyncio.wait_for(asyncio.gather(*waits), 5)
    assert woken == [(1, 1), (2, 2), (3, 3)]
    with pytest.raises(TimeoutError):
        await gives_up
    await asyncio.sleep(0.01)
    assert proc._pump is not None and proc._pump.done()
    assert proc.stats.rejected["msgpack"] == 3
    task.cancel()
    with pytest.raises((asyncio.CancelledError, ExceptionGroup)):
        await task
