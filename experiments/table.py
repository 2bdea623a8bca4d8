"""Table 1 of the paper: the three schemes over many seeds, beside the paper's values."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

from experiments.config import PAPER_TABLE1, SCHEMES, ExperimentConfig
from experiments.inprocess import run_inprocess
from experiments.metrics import episode_metrics, relative_error, summarise

#: Metric key in a scheme's summary → key prefix in PAPER_TABLE1, printed name, unit.
COLUMNS: tuple[tuple[str, str, str, str], ...] = (
    ("time_to_honeypot_s", "time", "time to reach honeypot", "s"),
    ("worst_case_miss_m", "miss", "worst-case miss distance", "m"),
    ("max_separation_m", "sep", "maximum separation", "m"),
)


def compute_table(
    config: ExperimentConfig,
    seeds: Sequence[int],
    schemes: Sequence[str] = tuple(SCHEMES),
    progress: Callable[[str, float], None] | None = None,
) -> dict[str, Any]:
    """Run every scheme over ``seeds`` in process and summarise as Table 1.

    Returns the JSON document of ``decoynet table --json``.
    """
    out: dict[str, Any] = {}
    for name in schemes:
        cfg = config.with_scheme(name)
        t0 = time.perf_counter()
        trace = run_inprocess(cfg.world, cfg.learner, seeds)
        metrics = episode_metrics(cfg.world, trace)
        summary = summarise(metrics)
        summary["per_seed"] = [{"seed": int(s), **m.as_dict()}
                               for s, m in zip(seeds, metrics, strict=True)]
        summary["wall_s"] = time.perf_counter() - t0
        out[name] = summary
        if progress is not None:
            progress(name, summary["wall_s"])
    return {
        "scenario": config.world.scenario,
        "seeds": len(seeds),
        "first_seed": int(seeds[0]) if len(seeds) else None,
        "schemes": out,
        "paper": PAPER_TABLE1,
    }


def _cell(stat: dict[str, float | None], unit: str) -> str:
    mean, std = stat["mean"], stat["std"]
    if mean is None or std is None:
        return "not reached"
    return f"{mean:.1f} ± {std:.1f} {unit}"


def _paper_cell(name: str, prefix: str, unit: str) -> str:
    row = PAPER_TABLE1[name]
    mean, std = row[f"{prefix}_mean"], row[f"{prefix}_std"]
    if mean is None or std is None:
        return "not reached"
    return f"{mean:.1f} ± {std:.1f} {unit}"


def format_table(table: dict[str, Any]) -> str:
    """Table 1, ours beside the paper's, with the relative difference of each mean."""
    lines = [
        f"Table 1 — scenario {table['scenario']!r}, {table['seeds']} seeds "
        "(mean ± sample std; time over the seeds that reached)",
        "",
    ]
    header = f"{'scheme':<18} {'reached':>8}  " + "  ".join(
        f"{title:<38}" for _, _, title, _ in COLUMNS
    )
    lines.append(header)
    lines.append("-" * len(header))
    for name, s in table["schemes"].items():
        ours = f"{name:<18} {s['reached_fraction']:>8.0%}  " + "  ".join(
            f"{_cell(s[key], unit):<38}" for key, _, _, unit in COLUMNS
        )
        paper_reached = "0%" if PAPER_TABLE1[name]["time_mean"] is None else "100%"
        paper = f"{'  paper':<18} {paper_reached:>8}  " + "  ".join(
            f"{_paper_cell(name, prefix, unit):<38}" for _, prefix, _, unit in COLUMNS
        )
        diffs = []
        for key, prefix, _, _ in COLUMNS:
            err = relative_error(s[key]["mean"], PAPER_TABLE1[name][f"{prefix}_mean"])
            diffs.append("" if err is None else f"{err:+.1%}{'' if abs(err) <= 0.15 else ' (!)'}")
        delta = f"{'  difference':<18} {'':>8}  " + "  ".join(f"{d:<38}" for d in diffs)
        lines += [ours, paper, delta]
    lines.append("")
    lines.append("(!) more than 15 % from the paper; README.md explains each such cell.")
    return "\n".join(lines)
