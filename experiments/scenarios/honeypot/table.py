"""Table 1 of the paper: the three schemes over many seeds, beside the paper's values."""

from __future__ import annotations

import multiprocessing as mp
import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from experiments.config import ExperimentConfig
from experiments.scenarios.honeypot.batch import run_inprocess
from experiments.scenarios.honeypot.metrics import (
    EpisodeMetrics,
    episode_metrics,
    relative_error,
    summarise,
)
from experiments.scenarios.honeypot.schemes import PAPER_SCHEMES, PAPER_TABLE1

#: Metric key in a scheme's summary → key prefix in PAPER_TABLE1, printed name, unit.
COLUMNS: tuple[tuple[str, str, str, str], ...] = (
    ("time_to_honeypot_s", "time", "time to reach honeypot", "s"),
    ("worst_case_miss_m", "miss", "worst-case miss distance", "m"),
    ("max_separation_m", "sep", "maximum separation", "m"),
)


def _scheme_metrics(config: ExperimentConfig, scheme: str,
                    seeds: Sequence[int]) -> tuple[list[EpisodeMetrics], float]:
    """One scheme over ``seeds`` in process: each episode's metrics, and the wall time."""
    cfg = config.with_scheme(scheme)
    t0 = time.perf_counter()
    metrics = episode_metrics(cfg.world, run_inprocess(cfg.world, cfg.learner, seeds))
    return metrics, time.perf_counter() - t0


def compute_table(
    config: ExperimentConfig,
    seeds: Sequence[int],
    schemes: Sequence[str] = PAPER_SCHEMES,
    progress: Callable[[str, float], None] | None = None,
    workers: int | None = None,
) -> dict[str, Any]:
    """Run every scheme over ``seeds`` in process and summarise as Table 1.

    The seeds of each scheme are split into one batch per worker process (``workers``,
    by default one per CPU): an episode's metrics do not depend on the batch it ran in,
    so the table is the same, to the last digit, as from one batch.

    Returns the JSON document of ``decoynet table --json``.
    """
    workers = max(1, min(workers or os.cpu_count() or 1, len(seeds)))
    chunks = [list(seeds[k::workers]) for k in range(workers)]  # interleaved: even loads
    jobs = [(scheme, chunk) for scheme in schemes for chunk in chunks if chunk]
    if workers == 1:
        done = [_scheme_metrics(config, scheme, chunk) for scheme, chunk in jobs]
    else:
        with ProcessPoolExecutor(workers, mp_context=mp.get_context("fork")) as pool:
            done = list(pool.map(_scheme_metrics, [config] * len(jobs),
                                 [scheme for scheme, _ in jobs], [chunk for _, chunk in jobs]))
    out: dict[str, Any] = {}
    for scheme in schemes:
        by_seed: dict[int, EpisodeMetrics] = {}
        wall = 0.0
        for (name, chunk), (metrics, wall_s) in zip(jobs, done, strict=True):
            if name == scheme:
                by_seed.update(zip(chunk, metrics, strict=True))
                wall += wall_s
        ordered = [by_seed[s] for s in seeds]
        summary = summarise(ordered)
        summary["wall_s"] = wall  # CPU-side seconds of its batches, over the workers
        summary["per_seed"] = [{"seed": int(s), **m.as_dict()}
                               for s, m in zip(seeds, ordered, strict=True)]
        out[scheme] = summary
        if progress is not None:
            progress(scheme, wall)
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
        if name not in PAPER_TABLE1:  # a scheme beyond the paper: ours alone
            lines.append(ours)
            continue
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
    lines.append("(!) more than 15 % from the paper; docs/paper.md explains each such cell.")
    return "\n".join(lines)


def plot_table(table: dict[str, Any], path: Path) -> Path:
    """Each metric of the table as bars (mean ± std) per scheme, the paper's means beside
    them as markers (where the paper has the scheme)."""
    import matplotlib as mpl

    mpl.use("Agg")
    import matplotlib.pyplot as plt

    names = list(table["schemes"])
    fig, axes = plt.subplots(1, len(COLUMNS), figsize=(4.2 * len(COLUMNS), 3.8), dpi=120)
    for ax, (key, prefix, title, unit) in zip(axes, COLUMNS, strict=True):
        means = [table["schemes"][n][key]["mean"] for n in names]
        stds = [table["schemes"][n][key]["std"] or 0.0 for n in names]
        xs = range(len(names))
        ax.bar(xs, [m if m is not None else 0.0 for m in means], yerr=stds, capsize=4,
               color="tab:blue", alpha=0.8, label="decoynet")
        paper = [PAPER_TABLE1.get(n, {}).get(f"{prefix}_mean") for n in names]
        ax.plot([x for x, p in zip(xs, paper, strict=True) if p is not None],
                [p for p in paper if p is not None], "D", color="tab:red",
                label="paper's Table 1")
        ax.set_xticks(list(xs), [n.replace("rm_rho_", "ρ = ").replace("_over_", "/")
                                 for n in names], rotation=20, fontsize=8)
        ax.set_title(f"{title} ({unit})", fontsize=9)
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"{table['seeds']} seeds, scenario {table['scenario']!r} (mean ± std)",
                 fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path
