"""Benchmarks that print figures and write JSON (never timed tests)."""

from __future__ import annotations

import asyncio
import platform
import time
from typing import Any

import numpy as np

from experiments.config import SCHEMES, ExperimentConfig
from experiments.inprocess import run_inprocess
from experiments.table import compute_table


def machine() -> dict[str, Any]:
    """A description of the machine the figures come from."""
    import os

    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "machine": platform.machine(),
        "processor": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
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
        echo = subprocess.Popen([sys.executable, "-m", "experiments.echo", endpoint, prefix])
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


async def lockstep(n_agents: int = 4, agents_per_process: int = 1,
                   realtime_speed: float | None = None,
                   max_time_s: float | None = None) -> dict[str, Any]:
    """A paper episode as world + decoy processes; the world's ticks per second, traffic."""
    import tempfile
    from pathlib import Path

    from experiments.processes import LaunchOptions, launch

    data: dict[str, Any] = {"world": {"n_agents": n_agents}}
    if max_time_s is not None:
        data["world"]["max_time_s"] = max_time_s
    if realtime_speed is not None:
        data["runtime"] = {"realtime": True, "speed": realtime_speed}
    cfg = ExperimentConfig.model_validate(data)
    with tempfile.TemporaryDirectory(prefix="decoynet-bench-") as tmp:
        result = await launch(cfg, LaunchOptions(out=Path(tmp),
                                                 agents_per_process=agents_per_process))
    ep = result.world["episodes"][0]
    ticks = ep["ticks"] + 1
    traffic = result.world.get("traffic", {})
    msgs = traffic.get("world_published", 0) + traffic.get("decoys_published", 0)
    size = traffic.get("world_published_bytes", 0) + traffic.get("decoys_published_bytes", 0)
    out = {"n_agents": n_agents, "agents_per_process": agents_per_process, "ticks": ticks,
           "wall_s": ep["wall_s"], "ticks_per_s": ticks / ep["wall_s"],
           "tick_ms": 1e3 * ep["wall_s"] / ticks, "late_actions": ep["late_actions"],
           "msgs_per_tick": msgs / ticks, "bytes_per_tick": size / ticks,
           "peak_rss_mib": max(traffic.get("world_peak_rss_mib", 0.0),
                               traffic.get("decoy_peak_rss_mib", 0.0))}
    if realtime_speed is not None:
        jitter = np.asarray(result.world.get("tick_jitter_ms", [0.0]))
        out.update(speedup=realtime_speed, jitter_p50_ms=float(np.percentile(jitter, 50)),
                   jitter_p99_ms=float(np.percentile(jitter, 99)))
    return out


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
    ``processes_up_to``), and decoys as asyncio tasks in four processes."""
    rows: list[dict[str, Any]] = []
    for n in ns:
        rows.append(scaling_inprocess(n))
        if n <= processes_up_to:
            r = asyncio.run(lockstep(n, 1, max_time_s=max_time_s))
            rows.append({**r, "mode": "processes"})
        r = asyncio.run(lockstep(n, max(1, n // 4), max_time_s=max_time_s))
        rows.append({**r, "mode": "tasks"})
    return rows


def run_bench(seeds: int = 100, scale: bool = True) -> dict[str, Any]:
    """Every benchmark, in one run on this machine."""
    result: dict[str, Any] = {"machine": machine(), "inprocess": bench_inprocess(seeds)}
    rtt = asyncio.run(zenoh_rtt())
    result["zenoh_rtt_us"] = rtt
    ls = asyncio.run(lockstep(4))
    ls["tick_over_rtt"] = (1e6 / ls["ticks_per_s"]) / rtt["median"]
    result["lockstep"] = ls
    tasks = asyncio.run(lockstep(4, agents_per_process=4))
    tasks["tick_over_rtt"] = (1e6 / tasks["ticks_per_s"]) / rtt["median"]
    result["lockstep_tasks"] = tasks
    runs = [asyncio.run(lockstep(4, realtime_speed=s)) for s in (1.0, 10.0)]
    result["realtime"] = runs[0]
    result["realtime_runs"] = runs
    if scale:
        result["scaling"] = scaling()
    return result


def targets(result: dict[str, Any]) -> list[str]:
    """Each target, met or missed and by how much."""
    out = []

    def line(name: str, value: float, limit: float, unit: str, lower_is_better: bool) -> None:
        met = value <= limit if lower_is_better else value >= limit
        factor = value / limit if lower_is_better else limit / value
        verdict = "met" if met else f"MISSED by a factor {factor:.1f}"
        out.append(f"  {name:<44} {value:>8.2f} {unit:<9} target "
                   f"{'<=' if lower_is_better else '>='} {limit:g}: {verdict}")

    line("decoynet table, 100 seeds", result["inprocess"]["table_wall_s"], 10.0, "s", True)
    ls = result["lockstep"]
    line("lock-step ticks/s, world + 4 processes", ls["ticks_per_s"], 1000.0, "ticks/s",
         False)
    line("lock-step tick / raw round trip", ls["tick_over_rtt"], 3.0, "", True)
    line("real-time p99 jitter at speed-up 1", result["realtime"]["jitter_p99_ms"], 2.0, "ms",
         True)
    if not (ls["ticks_per_s"] >= 1000.0):
        out.append("  (where a lock-step tick goes: README.md, Performance)")
    return out


def format_bench(result: dict[str, Any]) -> str:
    """A readable table of the benchmark's figures."""
    ip = result["inprocess"]
    m = result["machine"]
    rtt = result["zenoh_rtt_us"]
    return "\n".join([
        f"machine: {m['cpus']} CPUs, {m['processor']}, Python {m['python']}, "
        f"NumPy {m['numpy']}",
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
        "real time, world + 4 decoy processes: tick jitter",
        *(f"  speed-up {r['speedup']:>4.0f}                   p50 {r['jitter_p50_ms']:>6.2f} ms"
          f"   p99 {r['jitter_p99_ms']:>6.2f} ms   late actions {r['late_actions']}"
          for r in result["realtime_runs"]),
        "targets",
        *targets(result),
        *(["scaling (5 s of simulated time; tasks: N/4 decoys in each of 4 processes)",
           f"  {'N':>3} {'mode':<10} {'tick ms':>9} {'msgs/tick':>10} {'bytes/tick':>11} "
           f"{'peak MiB':>9}"]
          + [f"  {r['n_agents']:>3} {r['mode']:<10} {r['tick_ms']:>9.2f} "
             f"{r['msgs_per_tick']:>10.1f} {r['bytes_per_tick']:>11.0f} "
             f"{r['peak_rss_mib']:>9.0f}" for r in result.get("scaling", [])]),
    ])
