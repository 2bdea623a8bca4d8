"""Benchmarks that print figures and write JSON (never timed tests)."""

from __future__ import annotations

import asyncio
import os
import platform
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from comms import loop as event_loop
from experiments.config import ExperimentConfig
from experiments.native import compiled
from experiments.processes import LAUNCHER_LOOP
from experiments.scenarios.honeypot.batch import run_inprocess
from experiments.scenarios.honeypot.schemes import SCHEMES
from experiments.scenarios.honeypot.table import compute_table


def machine() -> dict[str, Any]:
    """A description of the machine the figures come from."""
    import os

    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "machine": platform.machine(),
        "processor": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "compiled": compiled(),  # the runtime's modules that ran compiled (mypyc)
    }


def bench_inprocess(seeds: int = 100) -> dict[str, Any]:
    """In-process engine: agent-steps per second and Table 1's wall time at ``seeds``."""
    cfg = ExperimentConfig()
    steps = 0
    t0 = time.perf_counter()
    for name in SCHEMES:
        c = cfg.with_scheme(name)
        trace = run_inprocess(c.world, c.learner, range(seeds))
        steps += trace.ticks * seeds * c.world.n_agents
    engine_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    compute_table(cfg, list(range(seeds)))
    table_s = time.perf_counter() - t0
    return {
        "agent_steps_per_s": steps / engine_s,
        "table_wall_s": table_s,
        "table_seeds": seeds,
        "n_agents": cfg.world.n_agents,
        "n_headings": cfg.world.n_headings,
    }


async def zenoh_rtt(n: int = 2000, payload_bytes: int = 64) -> dict[str, float]:
    """Round trip between this process and an echo process, through the asyncio bridge."""
    import secrets
    import subprocess
    import sys

    from comms.session import SessionConfig
    from comms.zenoh_transport import ZenohTransport
    from experiments.processes import free_port

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    prefix = "decoynet-bench/" + secrets.token_hex(4)
    payload = b"x" * payload_bytes
    async with ZenohTransport.open(SessionConfig(listen=(endpoint,))) as t:
        pongs = t.subscribe(f"{prefix}/pong")
        ready = t.watch_tokens(f"{prefix}/ready")
        echo = subprocess.Popen([sys.executable, "-m", "experiments.echo", "rtt", endpoint, prefix])
        try:
            async with asyncio.timeout(60):
                await ready.get()
                for _ in range(200):  # warm-up
                    t.publish(f"{prefix}/ping", payload)
                    await pongs.get()
                rtts = np.empty(n)
                for k in range(n):
                    t0 = time.perf_counter()
                    t.publish(f"{prefix}/ping", payload)
                    await pongs.get()
                    rtts[k] = time.perf_counter() - t0
                t.publish(f"{prefix}/ping", b"")
                await pongs.get()
        finally:
            echo.wait(timeout=10)
    us = rtts * 1e6
    return {"median": float(np.median(us)), "p99": float(np.percentile(us, 99)),
            "n": n, "payload_bytes": payload_bytes}


def _message_sizes(n_agents: int) -> tuple[int, int]:
    """Encoded sizes of a tick's observation and action (which carries the next tick's
    share) in the paper scenario."""
    from comms.codec import encode
    from comms.messages import Action, Observation
    from experiments.scenarios.honeypot.world import HoneypotWorld
    from experiments.scenarios.honeypot.world_params import WorldParams

    world = HoneypotWorld(WorldParams(n_agents=n_agents))
    obs = world.observe(0)
    tag: dict[str, Any] = {"schema_name": world.schema.name,
                           "schema_version": world.schema.version, "episode": 0,
                           "tick": 100, "agent": 0}
    share = {k: obs[k] for k in ("ft", "heading", "attacker", "gamma", "los")}
    return (len(encode(Observation(**tag, data=obs))),
            len(encode(Action(**tag, data={"heading": 3}, report={
                "reward": -123.4, "max_avg_regret": 5.6, "fallback": False},
                forecast={**share, "position": obs["ft"]}))))


async def tick_floor(n_agents: int = 4, ticks: int = 2000, warmup: int = 200,
                     bare: bool = False, period_s: float = 0.0) -> dict[str, Any]:
    """The messaging floor of a lock-step tick: world + ``n_agents`` decoy processes with the
    same sessions (the world a router, the decoys its clients), bridge, keys, fan-out and
    message sizes as a run, and no work at all (no decoding, learning, stepping or
    recording). No run of this machine can tick faster.

    ``bare``: the paper's tick bare instead, the same messaging with the science of a run
    and none of its runtime (:class:`experiments.echo.BareWorld`, :class:`~experiments.
    echo.BareDecoy`): what a run's runtime adds is what a run costs beyond it. ``period_s``:
    a tick begins at most every ``period_s`` (real time's pace at speed-up 1 is 0.1 s)."""
    import secrets
    import subprocess
    import sys

    import msgpack

    from comms.session import SessionConfig
    from comms.transport import process_cpu_s
    from comms.zenoh_transport import ZenohTransport
    from experiments.echo import BareWorld
    from experiments.processes import free_port

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    prefix = "decoynet-bench/" + secrets.token_hex(4)
    obs_b, action_b = _message_sizes(n_agents)
    world = BareWorld(n_agents) if bare else None
    obs = [b"o" * obs_b] * n_agents
    async with ZenohTransport.open(SessionConfig(mode="router", listen=(endpoint,))) as t:
        actions = t.subscribe(f"{prefix}/action/*")
        ready = t.watch_tokens(f"{prefix}/ready/*")
        done = t.subscribe(f"{prefix}/done/*")
        kids = [subprocess.Popen([sys.executable, "-m", "experiments.echo", "tick", endpoint,
                                  prefix, str(i), str(n_agents), str(action_b),
                                  *(["bare"] if bare else [])])
                for i in range(n_agents)]
        try:
            async with asyncio.timeout(120 + (warmup + ticks) * period_s):
                up: set[str] = set()
                while len(up) < n_agents:
                    up.add((await ready.get()).key)
                await asyncio.sleep(0.2)  # the decoys' subscriptions reach each other
                turns = 0.0  # the decoys' turns: from the observations out to their messages in
                for k in range(warmup + ticks):
                    if k == warmup:
                        t0, cpu0, turns = time.perf_counter(), process_cpu_s(), 0.0
                    if k >= warmup and period_s > 0.0:
                        await asyncio.sleep(t0 + (k - warmup) * period_s - time.perf_counter())
                    if world is not None:
                        obs = world.observations()
                    for i in range(n_agents):
                        t.publish(f"{prefix}/obs/{i}", obs[i])
                    turn = time.perf_counter()
                    await actions.wait(n_agents)  # woken once, as the world is
                    taken = actions.take()
                    turns += time.perf_counter() - turn
                    if world is not None:
                        world.step([d.payload for d in taken])
                wall, cpu = time.perf_counter() - t0, process_cpu_s() - cpu0
                for i in range(n_agents):
                    t.publish(f"{prefix}/obs/{i}", b"")
                reports = [msgpack.unpackb((await done.get()).payload) for _ in kids]
        finally:
            for p in kids:
                p.wait(timeout=10)
    agents_cpu = sum(r["cpu_s"] for r in reports) * ticks / (warmup + ticks)
    heard = sum(r["heard"] for r in reports)
    return {"n_agents": n_agents, "ticks": ticks, "ticks_per_s": ticks / wall,
            "tick_ms": 1e3 * wall / ticks, "agents_turn_ms_per_tick": 1e3 * turns / ticks,
            "world_cpu_ms_per_tick": 1e3 * cpu / ticks,
            "agent_cpu_ms_per_tick": 1e3 * agents_cpu / ticks / n_agents,
            "cpu_ms_per_tick": 1e3 * (cpu + agents_cpu) / ticks,
            "msgs_per_tick": 2 * n_agents, "deliveries_per_tick": n_agents * (n_agents + 1),
            "states_heard": heard, "bytes": {"obs": obs_b, "action": action_b}}


def work_per_tick(n_agents: int = 4, seed: int = 0) -> dict[str, Any]:
    """The work of one lock-step tick, without any runtime: a paper episode with the world
    and the decoys called directly, each decoy's ``act`` on its peers' shares of the tick;
    CPU microseconds per decoy and tick, alone and with the ``n_agents`` decoys acting
    together as in one process (:func:`agents.protocol.act_together`), and for the world's
    step, observations and record."""
    from agents.protocol import Call, Heard, act_together
    from agents.seeding import run_seeds
    from experiments.scenarios import resolve

    cfg = ExperimentConfig()
    plugin = resolve(cfg.scenario)
    world = plugin.world(cfg.world)
    teams = [[plugin.agent(cfg.world, cfg.learner, i) for i in range(n_agents)]
             for _ in range(2)]  # acting alone, acting together: the same decisions
    for team in teams:
        for i, d in enumerate(team):
            d.start(run_seeds(seed, n_agents).agents[i])
    world.reset(seed)
    alone_s = together_s = world_s = 0.0
    ticks = 0
    while True:
        c0 = time.thread_time()
        obs = [world.observe(i) for i in range(n_agents)]
        world_s += time.thread_time() - c0
        shares = [d.share(world.tick, o) for d, o in zip(teams[0], obs, strict=True)]
        calls = [Call(world.tick, obs[i], {j: Heard(s, world.tick, 0)
                                           for j, s in enumerate(shares) if j != i})
                 for i in range(n_agents)]
        c0 = time.thread_time()
        actions = [d.act(*call).action for d, call in zip(teams[0], calls, strict=True)]
        c1 = time.thread_time()
        together = act_together(teams[1], calls)
        c2 = time.thread_time()
        alone_s, together_s = alone_s + c1 - c0, together_s + c2 - c1
        if [d.action for d in together] != actions:
            raise RuntimeError(f"decoys acting together decided otherwise at tick {world.tick}")
        c0 = time.thread_time()
        world.step(actions)
        world.record()
        over = world.done()
        world_s += time.thread_time() - c0
        ticks += 1
        if over:
            break
    per_decoy = 1e6 / (ticks * n_agents)
    return {"ticks": ticks, "decoy_us_per_tick": {"alone": alone_s * per_decoy,
                                                  f"hosted_{n_agents}": together_s * per_decoy},
            "world_us_per_tick": 1e6 * world_s / ticks}


def idle_penalty(gaps_s: tuple[float, ...] = (0.0, 0.01, 0.1), pieces: int = 30
                 ) -> dict[str, Any]:
    """The same piece of a tick's work (the world's observations encoded and decoded, its
    step, record and end test) back to back and after each of ``gaps_s`` of sleep: the
    thread's CPU per piece. What a real-time tick pays for beginning on cold caches, with
    no runtime in the way."""
    from comms.codec import decode, encode
    from comms.messages import Observation
    from experiments.scenarios import resolve

    cfg = ExperimentConfig()
    world = resolve(cfg.scenario).world(cfg.world)
    tag: dict[str, Any] = {"schema_name": world.schema.name,
                           "schema_version": world.schema.version, "episode": 0}
    heading = {"heading": cfg.world.n_headings // 4}

    def piece() -> None:
        for i in range(cfg.world.n_agents):
            decode(encode(Observation(**tag, tick=world.tick, agent=i,
                                      data=world.observe(i))))
        world.step([heading] * cfg.world.n_agents)
        world.record()
        if world.done():
            world.reset(0)

    world.reset(0)
    us: dict[str, float] = {}
    for gap in gaps_s:
        for _ in range(5):
            piece()
        cpu = 0.0
        for _ in range(pieces):
            time.sleep(gap)
            c0 = time.thread_time()
            piece()
            cpu += time.thread_time() - c0
        us[f"gap_{round(1e3 * gap)}ms"] = 1e6 * cpu / pieces
    first = next(iter(us.values()))  # the first gap's
    return {"us_per_piece": us, "ratio_to_back_to_back": {k: v / first for k, v in us.items()}}


def links_cost(ticks: int = 600, repeats: int = 3) -> dict[str, Any]:
    """What the links cost a decoy per tick under Gilbert–Elliott loss and 2 ± 2 ticks of
    latency, with three peers: its inbox's work (arrivals, what is due, what it heard),
    in microseconds at ticks 100 and 600 (medians over ``repeats`` episodes of the mean
    over the 20 ticks around each)."""
    from agents.inbox import Inbox
    from comms.links import UnreliableLinks
    from comms.messages import Share
    from comms.params import NetworkParams
    from comms.topology import adjacency

    network = NetworkParams.model_validate({"faults": {"default": {
        "gilbert_elliott": [0.05, 0.3, 0.8, 0.02], "latency_ticks": 2, "jitter_ticks": 2}}})
    n = 4
    adj, settings = adjacency(network.topology, n)
    data = {"ft": np.zeros(2), "heading": 0, "attacker": np.ones(2), "gamma": 0.0, "los": 0.0,
            "position": np.zeros(2)}
    at: dict[int, list[float]] = {100: [], ticks: []}
    for r in range(repeats):
        box = Inbox(me=0, n=n, network=network,
                    impairment=UnreliableLinks(network.faults, adj, settings, r, 0.1))
        spent: dict[int, float] = {}
        for tick in range(ticks + 11):
            t0 = time.perf_counter()
            box.advance(tick)
            for j in range(1, n):
                box.arrive(Share(
                    schema_name="bench", schema_version=1, episode=0, tick=tick, agent=j,
                    data=data, relayed=()))
            box.missing(tick, box.expected(tick, set(range(n))))
            box.heard(tick)
            box.used(tick)
            if tick % 64 == 0:
                box.forget(tick - 64)
            spent[tick] = time.perf_counter() - t0
        for mid in at:
            at[mid].append(1e6 * float(np.mean([spent[t] for t in range(mid - 10, mid + 10)])))
    return {"us_per_decoy_tick": {f"tick_{t}": float(np.median(v)) for t, v in at.items()},
            "ticks": ticks, "peers": n - 1}


#: The static topologies whose deliveries the benchmark counts (``range`` broadcasts).
STATIC_TOPOLOGIES = ("complete", "ring", "line", "star", "grid", "k_regular", "erdos_renyi")


def _deliveries(result_world: dict[str, Any], ticks: int) -> dict[str, float]:
    traffic = result_world.get("traffic", {})
    return {"peer": traffic.get("agents_received", 0) / ticks,
            "world": (traffic.get("world_published", 0)
                      + traffic.get("world_received", 0)) / ticks}


def deliveries_per_tick(n_agents: int = 16, max_time_s: float = 2.0) -> dict[str, Any]:
    """Messages delivered per lock-step tick, one decoy per process: the peers' (a decoy
    hears only the senders of its incoming links) and the world's (observations out,
    actions in), beside the topology's directed edges. Every static topology over the
    in-memory transport, and the ring over Zenoh."""
    import tempfile
    from pathlib import Path

    from comms.topology import adjacency
    from experiments.processes import LaunchOptions, launch, run_in_memory

    out: dict[str, Any] = {}
    for name in (*STATIC_TOPOLOGIES, "ring_zenoh"):
        topology = name.removesuffix("_zenoh")
        cfg = ExperimentConfig.model_validate({
            "world": {"n_agents": n_agents, "max_time_s": max_time_s},
            "network": {"topology": {"name": topology}}})
        with tempfile.TemporaryDirectory(prefix="decoynet-bench-") as tmp:
            if name.endswith("_zenoh"):
                result = event_loop.run(launch(cfg, LaunchOptions(out=Path(tmp))),
                                        loop=LAUNCHER_LOOP)
            else:
                result = event_loop.run(run_in_memory(cfg, Path(tmp)))
        ticks = sum(e["ticks"] for e in result.world["episodes"])
        edges = int(adjacency(cfg.network.topology, n_agents, cfg.seed)[0].sum())
        out[f"{name}_{n_agents}"] = {**_deliveries(result.world, ticks), "edges": edges,
                                     "world_expected": 2 * n_agents}
    return out


async def soak(episodes: int = 200, max_time_s: float = 3.0) -> dict[str, Any]:
    """``episodes`` lock-step episodes over Zenoh in one run (world + 4 decoy processes),
    Gilbert–Elliott loss on every link: whether each completed without a stall (a late
    action), and each process's resident memory after episode 10 and after the last."""
    import tempfile
    from pathlib import Path

    from experiments.processes import LaunchOptions, launch

    cfg = ExperimentConfig.model_validate({
        "episodes": episodes, "world": {"max_time_s": max_time_s},
        "network": {"faults": {"default": {"gilbert_elliott": [0.05, 0.3, 0.8, 0.02]}}}})
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="decoynet-bench-") as tmp:
        result = await launch(cfg, LaunchOptions(out=Path(tmp)))
    eps = result.world["episodes"]
    mark = min(10, episodes) - 1
    rss = {role: {"after_10": series[mark], "after_last": series[-1],
                  "growth": series[-1] / series[mark] - 1.0}
           for role, series in result.world["rss_mib_by_episode"].items() if series}
    return {"episodes": episodes, "completed": len(eps) if result.complete else 0,
            "stalled": sum(e["late_actions"] > 0 for e in eps),
            "ticks": sum(e["ticks"] for e in eps), "wall_s": time.perf_counter() - t0,
            "links_dropped": (result.world.get("links") or {}).get("dropped", 0),
            "rss_mib": rss}


async def work_in_memory(n_agents: int = 4, episodes: int = 2) -> dict[str, Any]:
    """The work of a lock-step tick without the network: the world node and one decoy
    process per decoy, all in this process and event loop over the in-memory transport,
    recording the trace as a run does; CPU per tick."""
    import tempfile
    from pathlib import Path

    from agents.node import AgentProcess
    from comms.memory import MemoryHub, MemoryTransport
    from experiments.processes import make_agent, world_node

    cfg = ExperimentConfig.model_validate({"episodes": episodes,
                                           "world": {"n_agents": n_agents}})
    hub = MemoryHub()
    with tempfile.TemporaryDirectory(prefix="decoynet-bench-") as tmp:
        world = world_node(cfg, "bench", MemoryTransport(hub), Path(tmp))
        decoys = [AgentProcess(MemoryTransport(hub), "bench", [i], make_agent)
                  for i in range(n_agents)]
        async with asyncio.TaskGroup() as tg:
            for d in decoys:
                tg.create_task(d.serve())
            report = await tg.create_task(world.serve())
        if world.trace is not None:
            world.trace.close()
    ticks = sum(e.ticks for e in report.episodes)
    cpu = sum(e.cpu_s for e in report.episodes)
    return {"n_agents": n_agents, "ticks": ticks, "cpu_ms_per_tick": 1e3 * cpu / ticks}


async def lockstep(n_agents: int = 4, agents_per_process: int = 1,
                   realtime_speed: float | None = None,
                   max_time_s: float | None = None) -> dict[str, Any]:
    """A paper episode as world + decoy processes; the world's ticks per second, traffic."""
    data: dict[str, Any] = {"world": {"n_agents": n_agents}}
    if max_time_s is not None:
        data["world"]["max_time_s"] = max_time_s
    if realtime_speed is not None:
        data["runtime"] = {"realtime": True, "speed": realtime_speed}
    return await launched(ExperimentConfig.model_validate(data), agents_per_process)


async def launched(cfg: ExperimentConfig, agents_per_process: int = 1) -> dict[str, Any]:
    """The first episode of ``cfg`` as world + agent processes over Zenoh: ticks per
    second, traffic, CPU per tick (and tick jitter in real time)."""
    import tempfile
    from pathlib import Path

    from experiments.processes import LaunchOptions, launch

    n_agents = cfg.n_agents
    with tempfile.TemporaryDirectory(prefix="decoynet-bench-") as tmp:
        result = await launch(cfg, LaunchOptions(out=Path(tmp),
                                                 agents_per_process=agents_per_process))
    ep = result.world["episodes"][0]
    ticks = ep["ticks"]
    traffic = result.world.get("traffic", {})
    msgs = traffic.get("world_published", 0) + traffic.get("agents_published", 0)
    size = traffic.get("world_published_bytes", 0) + traffic.get("agents_published_bytes", 0)
    out = {"n_agents": n_agents, "agents_per_process": agents_per_process, "ticks": ticks,
           "wall_s": ep["wall_s"], "ticks_per_s": ticks / ep["wall_s"],
           "tick_ms": 1e3 * ep["wall_s"] / ticks, "late_actions": ep["late_actions"],
           "agents_turn_ms_per_tick": 1e3 * ep["agents_turn_s"] / ticks,
           "msgs_per_tick": msgs / ticks, "bytes_per_tick": size / ticks,
           "peak_rss_mib": max(traffic.get("world_peak_rss_mib", 0.0),
                               traffic.get("agent_peak_rss_mib", 0.0)),
           "world_cpu_ms_per_tick": 1e3 * traffic.get("world_cpu_s", 0.0) / ticks,
           "agent_cpu_ms_per_tick": 1e3 * traffic.get("agents_cpu_s", 0.0) / ticks / n_agents,
           "cpu_ms_per_tick": 1e3 * (traffic.get("world_cpu_s", 0.0)
                                     + traffic.get("agents_cpu_s", 0.0)) / ticks}
    if cfg.runtime.realtime:
        jitter = np.asarray(result.world.get("tick_jitter_ms", [0.0]))
        out.update(speedup=cfg.runtime.speed, jitter_p50_ms=float(np.percentile(jitter, 50)),
                   jitter_p99_ms=float(np.percentile(jitter, 99)))
    return out


def null_config(ticks: int) -> ExperimentConfig:
    """The null scenario (:mod:`experiments.scenarios.null`, no work at all) for ``ticks``
    ticks, with the paper's four agents."""
    return ExperimentConfig.model_validate({"scenario": "null", "world": {"ticks": ticks}})


async def null_in_memory(ticks: int = 20_000) -> dict[str, Any]:
    """The null scenario in memory: the world node and one agent process per agent in
    this process over the in-memory transport (the node path of ``run --inprocess``),
    recording as any run; what the runtime costs without a network."""
    import tempfile
    from pathlib import Path

    from experiments.processes import run_in_memory

    cfg = null_config(ticks)
    with tempfile.TemporaryDirectory(prefix="decoynet-bench-") as tmp:
        result = await run_in_memory(cfg, Path(tmp))
    ep = result.world["episodes"][0]
    nodes = cfg.n_agents + 1
    cpu_ms = 1e3 * ep["cpu_s"] / ep["ticks"]
    return {"mode": "memory", "nodes": nodes, "ticks": ep["ticks"],
            "ticks_per_s": ep["ticks"] / ep["wall_s"], "cpu_ms_per_tick": cpu_ms,
            "overhead_us_per_node_tick": 1e3 * cpu_ms / nodes}


async def null_from_scratch(ticks: int = 20_000) -> dict[str, Any]:
    """The null scenario's tick in memory written from scratch, none of the runtime: the
    world and 4 agents as tasks on one event loop, with the same messages (encoded once,
    decoded once per publication as the in-memory run does), each payload checked against
    the schema, each agent keeping its peers' forecasts and reporting which it used, and
    the trace written a row per agent and tick. What the in-memory null run's work costs
    without its inbox, links, refusals by key and tick, decisions and wake-up machinery."""
    import tempfile
    from pathlib import Path

    from comms.codec import decode, encode
    from comms.messages import Action, Observation
    from comms.payload import check
    from comms.transport import process_cpu_s
    from experiments.scenarios.null import SCHEMA

    n = 4
    tag: dict[str, Any] = {"schema_name": SCHEMA.name, "schema_version": SCHEMA.version,
                           "episode": 0}
    inboxes: list[asyncio.Queue[bytes | None]] = [asyncio.Queue() for _ in range(n)]
    actions: asyncio.Queue[bytes] = asyncio.Queue()
    peers: list[list[bytes]] = [[] for _ in range(n)]

    async def agent(i: int) -> None:
        heard: dict[int, int] = {}
        while (payload := await inboxes[i].get()) is not None:
            obs = decode(payload)
            assert isinstance(obs, Observation) and check(obs.data, SCHEMA.obs) is None
            for p in peers[i]:
                a = decode(p, keep=True)  # the same bytes for the world and every peer
                if isinstance(a, Action) and a.forecast is not None and check(
                        a.forecast, SCHEMA.share) is None:
                    heard[a.agent] = a.tick + 1
            peers[i].clear()
            out = encode(Action(**tag, tick=obs.tick, agent=i, data={"a": 0},
                                heard=tuple((j, t, True) for j, t in sorted(heard.items())),
                                forecast={"x": float(i)}))
            for j in range(n):
                if j != i:
                    peers[j].append(out)
            actions.put_nowait(out)

    tasks = [asyncio.create_task(agent(i)) for i in range(n)]
    with tempfile.TemporaryDirectory(prefix="decoynet-bench-") as tmp:
        trace = (Path(tmp) / "trace.csv").open("w", encoding="utf-8")
        t0, cpu0 = time.perf_counter(), process_cpu_s()
        for tick in range(ticks):
            for i in range(n):
                inboxes[i].put_nowait(encode(Observation(**tag, tick=tick, agent=i,
                                                         data={"x": float(i)})))
            got: dict[int, Action] = {}
            while len(got) < n:
                a = decode(await actions.get(), keep=True)
                if isinstance(a, Action) and check(a.data, SCHEMA.action) is None:
                    got[a.agent] = a
            trace.write("".join(f"0,{tick},{i},{float(i)!r},{got[i].data['a']},"
                                f"{got[i].stale_peers}\n" for i in range(n)))
        wall, cpu = time.perf_counter() - t0, process_cpu_s() - cpu0
        trace.close()
    for q in inboxes:
        q.put_nowait(None)
    await asyncio.gather(*tasks)
    return {"mode": "memory, from scratch", "nodes": n + 1, "ticks": ticks,
            "ticks_per_s": ticks / wall, "cpu_ms_per_tick": 1e3 * cpu / ticks,
            "us_per_node_tick": 1e6 * cpu / ticks / (n + 1)}


def null_in_memory_runs(repeats: int = 3, ticks: int = 20_000) -> dict[str, Any]:
    """The null scenario in memory and its tick from scratch, ``ticks`` each, run
    ``repeats`` times in turn: the median run of each (a run of a few seconds in one
    process moves with the machine by a tenth), the from-scratch one beside the runtime's."""
    memory, scratch = [], []
    for _ in range(repeats):
        memory.append(event_loop.run(null_in_memory(ticks)))
        scratch.append(event_loop.run(null_from_scratch(ticks)))
    return {**_median_run(memory), "from_scratch": _median_run(scratch)}


def runtime_null(runs: list[dict[str, Any]], floor: dict[str, Any],
                 memory: dict[str, Any]) -> dict[str, Any]:
    """The null scenario's lock-step runs over Zenoh (the median beside every run) against
    the no-work floor of the same bench: its ratio, and what the runtime adds to the
    floor's CPU per node and tick; with the in-memory run beside."""
    run = _median_run(runs)
    nodes = run["n_agents"] + 1
    extra_ms = run["cpu_ms_per_tick"] - floor["cpu_ms_per_tick"]
    return {**run, "mode": "zenoh", "ratio_to_floor": run["ticks_per_s"] / floor["ticks_per_s"],
            "overhead_us_per_node_tick": 1e3 * extra_ms / nodes, "memory": memory}


def scaling_inprocess(n_agents: int) -> dict[str, Any]:
    """One episode of N decoy/attacker pairs in process: tick time and memory."""
    from comms.transport import peak_rss_mib

    cfg = ExperimentConfig.model_validate({"world": {"n_agents": n_agents}})
    t0 = time.perf_counter()
    trace = run_inprocess(cfg.world, cfg.learner, [0])
    wall = time.perf_counter() - t0
    return {"n_agents": n_agents, "mode": "inprocess", "ticks": trace.ticks + 1,
            "tick_ms": 1e3 * wall / (trace.ticks + 1), "msgs_per_tick": 0.0,
            "bytes_per_tick": 0.0, "peak_rss_mib": peak_rss_mib(),
            "agent_tick_us": 1e6 * wall / (trace.ticks + 1) / n_agents}


def scaling(ns: tuple[int, ...] = (4, 8, 16, 32, 64), max_time_s: float = 5.0,
            processes_up_to: int = 16) -> list[dict[str, Any]]:
    """Tick time, traffic and memory against N: in process, one process per decoy (up to
    ``processes_up_to``), and decoys as asyncio tasks in four processes; the largest N in
    two processes too (one per core here: each process decodes every other process's
    actions, so fewer processes decode fewer), and for three times as long (its target's
    figure: 50 ticks of it varied by a third from run to run)."""
    rows: list[dict[str, Any]] = []
    for n in ns:
        rows.append(scaling_inprocess(n))
        if n <= processes_up_to:
            r = event_loop.run(lockstep(n, 1, max_time_s=max_time_s), loop=LAUNCHER_LOOP)
            rows.append({**r, "mode": "processes"})
        largest = n == max(ns)
        span_s = 3 * max_time_s if largest else max_time_s
        r = event_loop.run(lockstep(n, max(1, n // 4), max_time_s=span_s), loop=LAUNCHER_LOOP)
        rows.append({**r, "mode": "tasks"})
        if largest:
            r = event_loop.run(lockstep(n, max(1, n // 2), max_time_s=span_s), loop=LAUNCHER_LOOP)
            rows.append({**r, "mode": "tasks_2"})
    return rows


async def swarm(n_agents: int = 256, degree: int = 6, agents_per_process: int = 64,
                max_time_s: float = 31.0, lockstep_s: float = 5.0) -> dict[str, Any]:
    """A swarm: the honeypot with ``n_agents`` decoys on a k-regular topology of ``degree``,
    hosted ``agents_per_process`` to a process, in real time at speed-up 1 for
    ``max_time_s`` of simulated time: late actions, tick jitter, CPU per decoy-tick; and
    its demand, ``lockstep_s`` of it in lock-step (:func:`_swarm_demand`)."""
    cfg = ExperimentConfig.model_validate({
        "world": {"n_agents": n_agents, "max_time_s": max_time_s},
        "network": {"topology": {"name": "k_regular", "k": degree}},
        "runtime": {"realtime": True, "speed": 1.0}})
    out = await launched(cfg, agents_per_process)
    out.update(degree=degree, simulated_s=out["ticks"] * cfg.world.dt_s,
               late_fraction=out["late_actions"] / (out["ticks"] * n_agents),
               cpu_ms_per_decoy_tick=out["cpu_ms_per_tick"] / n_agents,
               demand=await _swarm_demand(cfg, agents_per_process, lockstep_s))
    return out


async def _swarm_demand(cfg: ExperimentConfig, agents_per_process: int, max_time_s: float
                        ) -> dict[str, Any]:
    """What a tick of the swarm ``cfg`` asks of the machine: its CPU per tick in lock-step
    (nothing late, no tick waiting for the clock, none asked again), for ``max_time_s`` of
    simulated time. Real time at speed-up 1 keeps up only where this fits in a tick's
    ``dt_s`` on the cores there are."""
    lock = cfg.model_validate({**cfg.model_dump(), "world": {
        **cfg.world.model_dump(), "max_time_s": max_time_s}, "runtime": {
        "resend_after_s": _SWARM_RESEND_S}})
    run = await launched(lock, agents_per_process)
    cores = os.cpu_count() or 1
    return {"ticks": run["ticks"], "tick_ms": run["tick_ms"],
            "cpu_ms_per_tick": run["cpu_ms_per_tick"],
            "world_cpu_ms_per_tick": run["world_cpu_ms_per_tick"],
            "agent_cpu_ms_per_tick": run["agent_cpu_ms_per_tick"],
            "cores": cores, "of_real_time": run["cpu_ms_per_tick"] / (
                1e3 * cfg.world.dt_s * cores)}


#: The swarm's lock-step ticks outlast the default ``resend_after_s``: long enough that its
#: demand is measured with nothing asked again.
_SWARM_RESEND_S = 10.0


def _quiet(line: str) -> None:
    """Progress lines nobody reads."""


def dask_sweep(cells: int = 40, seeds: int = 10, workers: int = 2) -> dict[str, Any]:
    """A ``cells``-cell in-process sweep (the attack bearing all round, ``seeds`` each) on
    the local executor and on a local Dask cluster of ``workers`` processes; the cluster's
    start is timed apart from the sweep."""
    import tempfile
    from pathlib import Path

    from experiments.executors import DaskExecutor, LocalExecutor, quiet_dask
    from experiments.sweep import SweepSpec, run_sweep

    bearings = [float(b) for b in np.linspace(0.0, 360.0, cells, endpoint=False)]
    spec = SweepSpec(mode="inprocess", seeds=seeds,
                     grid={"world.attack_bearing_deg": bearings})
    out: dict[str, Any] = {"cells": cells, "seeds_per_cell": seeds, "workers": workers}
    with tempfile.TemporaryDirectory(prefix="decoynet-bench-") as tmp:
        t0 = time.perf_counter()
        run_sweep(spec, Path(tmp) / "local", _quiet, LocalExecutor())
        out["local_s"] = time.perf_counter() - t0
        try:
            import distributed
        except ImportError:
            return {**out, "dask_s": None, "speedup": None}
        quiet_dask()
        t0 = time.perf_counter()
        with distributed.LocalCluster(n_workers=workers, threads_per_worker=1,  # type: ignore[no-untyped-call]
                                      processes=True, dashboard_address=None) as cluster:
            out["cluster_start_s"] = time.perf_counter() - t0
            t0 = time.perf_counter()
            run_sweep(spec, Path(tmp) / "dask", _quiet,
                      DaskExecutor(cluster.scheduler_address))
            out["dask_s"] = time.perf_counter() - t0
    out["speedup"] = out["local_s"] / out["dask_s"]
    return out


def run_bench(seeds: int = 100, scale: bool = True,
              on_progress: Callable[[str], None] = lambda _: None) -> dict[str, Any]:
    """Every benchmark, in one run on this machine."""
    on_progress(f"in-process engine and decoynet table at {seeds} seeds")
    result: dict[str, Any] = {"machine": machine(), "inprocess": bench_inprocess(seeds)}
    on_progress("Zenoh round trip; lock-step episodes; the no-work tick")
    rtt = event_loop.run(zenoh_rtt())
    result["zenoh_rtt_us"] = rtt
    # The paper episode (one process per decoy, and 4 in one), the no-work tick, the bare
    # tick and the null scenario, interleaved 3 times: medians.
    episodes, floors4, bares, nulls, hosted = [], [], [], [], []
    for _ in range(3):
        episodes.append(event_loop.run(lockstep(4), loop=LAUNCHER_LOOP))
        floors4.append(event_loop.run(tick_floor(4)))
        bares.append(event_loop.run(tick_floor(4, bare=True)))
        nulls.append(event_loop.run(launched(null_config(3000)), loop=LAUNCHER_LOOP))
        hosted.append(event_loop.run(lockstep(4, agents_per_process=4), loop=LAUNCHER_LOOP))
    ls = _median_run(episodes)
    ls["tick_over_rtt"] = (1e6 / ls["ticks_per_s"]) / rtt["median"]
    floors = [event_loop.run(tick_floor(n)) for n in (1, 2)] + [_median_run(floors4)]
    for floor in floors:
        floor["tick_over_rtt"] = 1e3 * floor["tick_ms"] / rtt["median"]
    bare = _median_run(bares)
    bare["ratio_to_floor"] = bare["ticks_per_s"] / floors[-1]["ticks_per_s"]
    ls["ratio_to_floor"] = ls["ticks_per_s"] / floors[-1]["ticks_per_s"]
    ls["ratio_to_bare"] = ls["ticks_per_s"] / bare["ticks_per_s"]
    result["lockstep"] = ls
    result["floor"] = floors[-1]
    result["floor_by_n"] = floors
    result["bare"] = bare
    result["runtime_null"] = runtime_null(nulls, floors[-1], null_in_memory_runs())
    on_progress("the work of a tick; the links; deliveries per topology; a soak")
    result["work"] = _median_work([work_per_tick() for _ in range(3)])
    result["work_in_memory"] = event_loop.run(work_in_memory(4))
    result["links_cost"] = links_cost()
    result["deliveries_per_tick"] = deliveries_per_tick()
    result["soak"] = event_loop.run(soak(), loop=LAUNCHER_LOOP)
    tasks = _median_run(hosted)
    tasks["tick_over_rtt"] = (1e6 / tasks["ticks_per_s"]) / rtt["median"]
    result["lockstep_tasks"] = tasks
    on_progress("real-time episodes at speed-up 1 and 10")
    runs = [event_loop.run(lockstep(4, realtime_speed=s), loop=LAUNCHER_LOOP)
            for s in (1.0, 10.0)]
    result["realtime"] = runs[0]
    result["realtime_runs"] = runs
    result["idle_penalty"] = idle_penalty()
    result["realtime_reference"] = realtime_reference(result["floor"], bare)
    on_progress("a 40-cell in-process sweep, local executor and 2 Dask workers")
    result["dask_sweep"] = dask_sweep()
    if scale:
        on_progress("scaling: N = 4, 8, 16, 32, 64")
        result["scaling"] = scaling()
        on_progress("a swarm: 256 decoys, k-regular of degree 6, real time for 30 s")
        result["swarm"] = event_loop.run(swarm(), loop=LAUNCHER_LOOP)
    return result


def realtime_reference(floor: dict[str, Any], bare: dict[str, Any], ticks: int = 200
                       ) -> dict[str, Any]:
    """The no-work tick and the bare tick at real time's pace (a tick every ``dt_s`` of the
    paper's world, speed-up 1): their CPU per tick, and its ratio to their own in lock-step
    (``floor``, ``bare``). What ticking at a human pace costs a tick on this machine with no
    runtime in the way."""
    period_s = ExperimentConfig().world.dt_s
    out: dict[str, Any] = {"period_s": period_s, "ticks": ticks}
    for name, lock in (("floor", floor), ("bare", bare)):
        paced = event_loop.run(tick_floor(4, ticks=ticks, warmup=20, bare=name == "bare",
                                          period_s=period_s),
                               loop=event_loop.chosen(paces_real_time=True))
        out[name] = {"cpu_ms_per_tick": paced["cpu_ms_per_tick"],
                     "world_cpu_ms_per_tick": paced["world_cpu_ms_per_tick"],
                     "agent_cpu_ms_per_tick": paced["agent_cpu_ms_per_tick"],
                     "ratio_to_lockstep": paced["cpu_ms_per_tick"] / lock["cpu_ms_per_tick"]}
    return out


def _median_work(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Each figure of :func:`work_per_tick`'s runs as its median, every run's beside it."""
    decoy = {k: float(np.median([r["decoy_us_per_tick"][k] for r in runs]))
             for k in runs[0]["decoy_us_per_tick"]}
    return {"ticks": runs[0]["ticks"], "decoy_us_per_tick": decoy,
            "world_us_per_tick": float(np.median([r["world_us_per_tick"] for r in runs])),
            "runs": runs}


def _median_run(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """The run of median ticks per second, with every run's figure beside it."""
    ordered = sorted(runs, key=lambda r: r["ticks_per_s"])
    return {**ordered[len(ordered) // 2], "runs_ticks_per_s": [r["ticks_per_s"] for r in runs]}


def targets(result: dict[str, Any]) -> list[str]:
    """Each target, met or missed and by how much."""
    out = []

    def line(name: str, value: float, limit: float, unit: str, lower_is_better: bool) -> None:
        met = value <= limit if lower_is_better else value >= limit
        factor = value / limit if lower_is_better else limit / value
        verdict = "met" if met else f"MISSED by a factor {factor:.1f}"
        out.append(f"  {name:<44} {value:>8.2f} {unit:<9} target "
                   f"{'<=' if lower_is_better else '>='} {limit:g}: {verdict}")

    ls, rt = result["lockstep"], result["realtime"]
    line("no-work tick, world + 4 processes", result["floor"]["ticks_per_s"], 1000.0,
         "ticks/s", False)
    if (null := result.get("runtime_null")) is not None:
        line("null scenario / no-work tick (Zenoh)", null["ratio_to_floor"], 0.7, "", False)
        line("null: runtime's CPU per node-tick (Zenoh)", null["overhead_us_per_node_tick"],
             150.0, "us", True)
        line("null in memory, 5 nodes", null["memory"]["ticks_per_s"], 5000.0, "ticks/s",
             False)
        line("null in memory: CPU per node-tick", null["memory"]["overhead_us_per_node_tick"],
             40.0, "us", True)
    line("lock-step ticks/s, world + 4 processes", ls["ticks_per_s"], 700.0, "ticks/s",
         False)
    if "ratio_to_floor" in ls:
        line("lock-step / no-work tick", ls["ratio_to_floor"], 0.6, "", False)
    if "ratio_to_bare" in ls:
        line("lock-step / its bare tick", ls["ratio_to_bare"], 0.9, "", False)
    if (tasks := result.get("lockstep_tasks")) is not None:
        line("lock-step, 4 decoys in one process", tasks["ticks_per_s"], 600.0, "ticks/s",
             False)
    if "work" in result:
        work = result["work"]
        line("a decoy's work per tick", work["decoy_us_per_tick"]["alone"], 120.0, "us", True)
        line("per decoy, 4 in one process", work["decoy_us_per_tick"]["hosted_4"], 60.0, "us",
             True)
        line("the world's work per tick", work["world_us_per_tick"], 100.0, "us", True)
    if "links_cost" in result:
        cost = result["links_cost"]["us_per_decoy_tick"]
        line("links at tick 600 / at tick 100", cost["tick_600"] / cost["tick_100"], 1.2, "",
             True)
    line("decoynet table, 100 seeds", result["inprocess"]["table_wall_s"], 3.0, "s", True)
    line("real-time p99 jitter at speed-up 1", rt["jitter_p99_ms"], 2.0, "ms", True)
    if (big := _tasks_at(result, 64)) is not None:
        line(f"64 decoys, complete graph, {64 // big['agents_per_process']} processes: "
             f"ms per decoy-tick", big["tick_ms"] / 64, 0.3, "ms", True)
    if (sw := result.get("swarm")) is not None:
        line("swarm of 256, real time: late actions", 100.0 * sw["late_fraction"], 1.0, "%",
             True)
        line("swarm of 256, real time: p99 tick jitter", sw["jitter_p99_ms"], 10.0, "ms", True)
    if "soak" in result:
        soaked = result["soak"]
        growth = max(r["growth"] for r in soaked["rss_mib"].values())
        line(f"soak: episodes completed of {soaked['episodes']}", soaked["completed"],
             soaked["episodes"], "", False)
        line("soak: largest memory growth, episode 10 to last", 100.0 * growth, 10.0, "%",
             True)
    return out


def _tasks_at(result: dict[str, Any], n_agents: int) -> dict[str, Any] | None:
    """The fastest scaling row of ``n_agents`` decoys as tasks (in four processes, or in
    two), if measured."""
    rows = [r for r in result.get("scaling", []) if r["mode"].startswith("tasks")
            and r["n_agents"] == n_agents]
    return min(rows, key=lambda r: r["tick_ms"]) if rows else None


def _format_new(result: dict[str, Any]) -> list[str]:
    """The work, links, deliveries and soak sections (absent from older reports)."""
    lines = []
    if (work := result.get("work")) is not None:
        lines.append(f"the work of a tick, no runtime: a decoy "
                     f"{work['decoy_us_per_tick']['alone']:.0f} us, the world "
                     f"{work['world_us_per_tick']:.0f} us")
    if (mem := result.get("runtime_null", {}).get("memory")) is not None:
        scratch = mem.get("from_scratch")
        lines.append(f"the null scenario in memory, 5 nodes: {mem['ticks_per_s']:.0f} ticks/s, "
                     f"{mem['overhead_us_per_node_tick']:.0f} us per node-tick"
                     + (f"; from scratch (its messages, checks and trace, none of the "
                        f"runtime) {scratch['ticks_per_s']:.0f} ticks/s, "
                        f"{scratch['us_per_node_tick']:.0f} us" if scratch else ""))
    if (cost := result.get("links_cost")) is not None:
        us = cost["us_per_decoy_tick"]
        lines.append(f"links under Gilbert-Elliott loss, 2 +- 2 ticks: {us['tick_100']:.0f} us "
                     f"per decoy-tick at tick 100, {us['tick_600']:.0f} us at tick 600")
    if (deliveries := result.get("deliveries_per_tick")) is not None:
        lines.append("deliveries per tick, one decoy per process: peers (directed edges), world")
        lines += [f"  {name:<18} {d['peer']:>7.1f} ({d['edges']:>3})   {d['world']:>5.1f}"
                  for name, d in deliveries.items()]
    if (idle := result.get("idle_penalty")) is not None:
        lines.append("the same piece of a tick's work after a sleep of "
                     + ", ".join(f"{k[4:]}: {v:.0f} us" for k, v in idle["us_per_piece"].items())
                     + " (cold caches)")
    if (ref := result.get("realtime_reference")) is not None:
        lines.append(f"CPU per tick at real time's pace (a tick every {ref['period_s']:g} s), "
                     "no runtime: "
                     + ", ".join(f"{label} {ref[k]['cpu_ms_per_tick']:.2f} ms "
                                 f"({ref[k]['ratio_to_lockstep']:.2f} x its lock-step)"
                                 for k, label in (("floor", "no work"), ("bare", "bare"))))
    if (sw := result.get("swarm")) is not None:
        lines.append(f"swarm: {sw['n_agents']} decoys in processes of {sw['agents_per_process']}"
                     f", k-regular of degree {sw['degree']}, real time, {sw['simulated_s']:.0f} s"
                     f": {100 * sw['late_fraction']:.2f} % late, jitter p50 "
                     f"{sw['jitter_p50_ms']:.1f} ms p99 {sw['jitter_p99_ms']:.1f} ms, "
                     f"{sw['cpu_ms_per_decoy_tick']:.3f} ms CPU per decoy-tick; its demand "
                     f"(lock-step): {sw['demand']['cpu_ms_per_tick']:.0f} ms CPU per tick "
                     f"(the world {sw['demand']['world_cpu_ms_per_tick']:.0f}), "
                     f"{sw['demand']['of_real_time']:.2f} of {sw['demand']['cores']} cores' "
                     f"real time")
    if (soaked := result.get("soak")) is not None:
        growth = max(r["growth"] for r in soaked["rss_mib"].values())
        lines.append(f"soak: {soaked['completed']} of {soaked['episodes']} episodes completed, "
                     f"{soaked['stalled']} stalled, {soaked['links_dropped']} messages lost; "
                     f"memory growth from episode 10 at most {100 * growth:.2f} %")
    return lines


def _format_turns(result: dict[str, Any]) -> list[str]:
    """How much of a lock-step tick is the decoys' turn, from the observations out to their
    messages in (absent from older reports): the rest is the world's."""
    runs = [(label, d) for label, d in (("paper episode", result["lockstep"]),
                                        ("messages only", result.get("floor")),
                                        ("bare", result.get("bare")))
            if d is not None and "agents_turn_ms_per_tick" in d]
    if not runs:
        return []
    return ["  the decoys' turn, ms of a tick: " + "; ".join(
        f"{label} {d['agents_turn_ms_per_tick']:.2f} of {d['tick_ms']:.2f}"
        for label, d in runs)]


def format_bench(result: dict[str, Any]) -> str:
    """A readable table of the benchmark's figures."""
    ip = result["inprocess"]
    m = result["machine"]
    rtt = result["zenoh_rtt_us"]
    return "\n".join([
        f"machine: {m['cpus']} CPUs, {m['processor']}, Python {m['python']}, "
        f"NumPy {m['numpy']}; the runtime "
        + (f"compiled ({len(m['compiled'])} modules)" if m.get("compiled") else "pure Python"),
        "in-process engine",
        f"  agent-steps per second      {ip['agent_steps_per_s']:>12,.0f}",
        f"  decoynet table ({ip['table_seeds']} seeds)   {ip['table_wall_s']:>10.2f} s",
        "Zenoh, two processes on loopback, through the callback-to-asyncio bridge",
        f"  round trip (64 B)            median {rtt['median']:>7.0f} us   p99 "
        f"{rtt['p99']:>7.0f} us",
        "lock-step, world + 4 decoys, paper episode",
        *(f"  {label:<28} {d['ticks_per_s']:>8.0f} ticks/s   tick = "
          f"{d['tick_over_rtt']:.1f} round trips"
          for label, d in (("one process per decoy", result["lockstep"]),
                           ("4 decoys in one process", result["lockstep_tasks"]))),
        *([f"  {'messages only (no work)':<28} {result['floor']['ticks_per_s']:>8.0f} "
           f"ticks/s   tick = {result['floor']['tick_over_rtt']:.1f} round trips"]
          if "floor" in result else []),
        *([f"  {'bare (science, no runtime)':<28} {result['bare']['ticks_per_s']:>8.0f} "
           f"ticks/s   {result['bare']['ratio_to_floor']:.2f} of the no-work tick; a run "
           f"keeps {result['lockstep']['ratio_to_bare']:.2f} of it"]
          if "bare" in result else []),
        *_format_turns(result),
        "CPU per lock-step tick (all threads; ms)        world   per decoy   total   cores",
        *(f"  {label:<44} {d['world_cpu_ms_per_tick']:>5.2f}   {d['agent_cpu_ms_per_tick']:>9.2f}"
          f"   {d['cpu_ms_per_tick']:>5.2f}   {d['cpu_ms_per_tick'] / d['tick_ms']:>5.2f}"
          for label, d in (("one process per decoy", result["lockstep"]),
                           ("messages only (no work)", result.get("floor")),
                           ("bare (science, no runtime)", result.get("bare")),
                           ("null scenario (no work, full runtime)",
                            result.get("runtime_null")))
          if d is not None and "cpu_ms_per_tick" in d),
        *(["the no-work tick against the number of decoy processes (2 CPUs here)",
            f"  {'decoys':>6} {'processes':>9} {'ticks/s':>8} {'round trips':>11} "
            f"{'CPU ms/tick':>11} {'cores busy':>10}"]
          + [f"  {f['n_agents']:>6} {f['n_agents'] + 1:>9} {f['ticks_per_s']:>8.0f} "
             f"{f['tick_over_rtt']:>11.1f} {f['cpu_ms_per_tick']:>11.2f} "
             f"{f['cpu_ms_per_tick'] / f['tick_ms']:>10.2f}"
             for f in result.get("floor_by_n", [])]),
        *([f"  {'the work alone: world + 4 decoys in one process, in-memory transport':<68}"
           f" {result['work_in_memory']['cpu_ms_per_tick']:>5.2f} ms"]
          if "work_in_memory" in result else []),
        *_format_new(result),
        "real time, world + 4 decoy processes: tick jitter",
        *(f"  speed-up {r['speedup']:>4.0f}                   p50 {r['jitter_p50_ms']:>6.2f} ms"
          f"   p99 {r['jitter_p99_ms']:>6.2f} ms   late actions {r['late_actions']}"
          for r in result["realtime_runs"]),
        *([f"sweep of {d['cells']} in-process cells ({d['seeds_per_cell']} seeds each): "
           f"local {d['local_s']:.1f} s, {d['workers']} Dask workers {d['dask_s']:.1f} s "
           f"(speed-up {d['speedup']:.2f}; the cluster started in {d['cluster_start_s']:.1f} s)"]
          if (d := result.get("dask_sweep")) and d.get("dask_s") else []),
        "targets",
        *targets(result),
        *(["scaling (5 s of simulated time, 15 s for the largest N; tasks: N/4 decoys in "
           "each of 4 processes, tasks_2: N/2 in each of 2)",
           f"  {'N':>3} {'mode':<10} {'tick ms':>9} {'msgs/tick':>10} {'bytes/tick':>11} "
           f"{'peak MiB':>9}"]
          + [f"  {r['n_agents']:>3} {r['mode']:<10} {r['tick_ms']:>9.2f} "
             f"{r['msgs_per_tick']:>10.1f} {r['bytes_per_tick']:>11.0f} "
             f"{r['peak_rss_mib']:>9.0f}" for r in result.get("scaling", [])]),
    ])
