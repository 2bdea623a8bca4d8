"""Helpers that run a world node and decoy processes together in one event loop."""

from __future__ import annotations

import asyncio
from collections.abc import Sequence
from contextlib import AsyncExitStack
from pathlib import Path

from agents.node import AgentProcess
from comms.messages import Action
from comms.session import SessionConfig
from comms.transport import Transport
from comms.zenoh_transport import ZenohTransport
from experiments.config import ExperimentConfig
from experiments.processes import make_agent, world_node
from experiments.scenarios.honeypot.batch import Trace
from experiments.scenarios.honeypot.records import read_trace
from world.node import WorldReport


async def zenoh_team(
    stack: AsyncExitStack, endpoint: str, n: int = 4
) -> tuple[Transport, list[Transport]]:
    """A world session listening on ``endpoint`` and ``n`` decoy sessions connected to it,
    each its own real Zenoh session in peer mode, closed with ``stack``."""
    world = await stack.enter_async_context(
        ZenohTransport.open(SessionConfig(listen=(endpoint,))))
    decoys: list[Transport] = [await stack.enter_async_context(ZenohTransport.open(
        SessionConfig(connect=(endpoint,), listen=("tcp/127.0.0.1:0",)))) for _ in range(n)]
    return world, decoys


async def run_nodes(
    cfg: ExperimentConfig,
    run: str,
    world_t: Transport,
    agent_ts: Sequence[Transport],
    groups: Sequence[Sequence[int]],
    out: Path,
    agents_first: bool = True,
) -> tuple[WorldReport, Trace]:
    """Serve one run: a world node on ``world_t``, decoy group k on ``agent_ts[k]``."""
    world = world_node(cfg, run, world_t, out)
    procs = [AgentProcess(t, run, ids, make_agent)
             for t, ids in zip(agent_ts, groups, strict=True)]
    async with asyncio.timeout(120), asyncio.TaskGroup() as tg:
        if agents_first:
            for p in procs:
                tg.create_task(p.serve())
            await asyncio.sleep(0)
        report_task = tg.create_task(world.serve())
        if not agents_first:
            await asyncio.sleep(0.05)
            for p in procs:
                tg.create_task(p.serve())
    if world.trace is not None:
        world.trace.close()
    trace, _ = read_trace(out / "trace.csv", cfg.world, cfg.learner, cfg.seed)
    return report_task.result(), trace


def honeypot_action(episode: int, tick: int, agent: int, heading: int) -> Action:
    """An action of the honeypot scenario, as a decoy (or a forger) sends it."""
    return Action(schema_name="honeypot", schema_version=1, episode=episode, tick=tick,
                  agent=agent, data={"heading": heading})
