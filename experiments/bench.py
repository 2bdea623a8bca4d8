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
                   realtime_speed: float | None = None) -> dict[str, Any]:
    """A full paper episode as world + decoy processes; the world's ticks per second."""
    import tempfile
    from pathlib import Path

    from experiments.processes import LaunchOptions, launch

    data: dict[str, Any] = {"world": {"n_agents": n_agents}}
    if realtime_speed is not None:
        data["runtime"] = {"realtime": True, "speed": realtime_speed}
    cfg = ExperimentConfig.model_validate(data)
    with tempfile.TemporaryDirectory(prefix="decoynet-bench-") as tmp:
        result = await launch(cfg, LaunchOptions(out=Path(tmp),
                                                 agents_per_process=agents_per_process))
    ep = result.world["episodes"][0]
    ticks = ep["ticks"] + 1
    out = {"n_agents": n_agents, "agents_per_process": agents_per_process, "ticks": ticks,
           "wall_s": ep["wall_s"], "ticks_per_s": ticks / ep["wall_s"],
           "late_actions": ep["late_actions"]}
    if realtime_speed is not None:
        jitter = np.asarray(result.world.get("tick_jitter_ms", [0.0]))
        out.update(speedup=realtime_speed, jitter_p50_ms=float(np.percentile(jitter, 50)),
                   jitter_p99_ms=float(np.percentile(jitter, 99)))
    return out


def run_bench(seeds: int = 100) -> dict[str, Any]:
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
    return result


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
    ])
