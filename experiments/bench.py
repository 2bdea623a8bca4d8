"""Benchmarks that print figures and write JSON (never timed tests)."""

from __future__ import annotations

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


def run_bench(seeds: int = 100) -> dict[str, Any]:
    """Every benchmark, in one run on this machine."""
    return {"machine": machine(), "inprocess": bench_inprocess(seeds)}


def format_bench(result: dict[str, Any]) -> str:
    """A readable table of the benchmark's figures."""
    ip = result["inprocess"]
    m = result["machine"]
    return "\n".join([
        f"machine: {m['cpus']} CPUs, {m['processor']}, Python {m['python']}, "
        f"NumPy {m['numpy']}",
        "in-process engine",
        f"  agent-steps per second      {ip['agent_steps_per_s']:>12,.0f}",
        f"  decoynet table ({ip['table_seeds']} seeds)   {ip['table_wall_s']:>10.2f} s",
    ])
