"""The paper's Figures 3–9 as PNGs, and the per-tick series behind them as CSV.

* Fig. 3 / 4 / 9: trajectories of the HVA, FTs, decoys, attackers and the honeypot
  (scenario ``behind`` / ``front`` / ``curved``);
* Fig. 5: separation of each FT pair; Fig. 6: range gate ``D`` per decoy;
* Fig. 7: miss distance ``dᵢ`` per decoy; Fig. 8: reward ``Uᵢ`` per decoy;
* Theorem 1: each decoy's largest positive average regret ``max_θ [R̄(θ)]⁺`` on a log
  axis (the theorem: it goes to zero under ρ = 1/t; a discounted ρ keeps it from it).

Every title names the run's learner (``label``); decoys are numbered from 0, as in the
trace and in ``--id``.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import matplotlib as mpl
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from experiments.records import csv_text, write_atomic
from experiments.scenarios.honeypot.batch import Trace
from experiments.scenarios.honeypot.records import TRACE_COLUMNS, trace_rows
from experiments.scenarios.honeypot.world_params import WorldParams

mpl.use("Agg")
import matplotlib.pyplot as plt

TRAJECTORY_FIGURE = {"behind": "fig3", "front": "fig4", "curved": "fig9"}


def _series_axes(title: str, ylabel: str, label: str) -> tuple[Figure, Axes]:
    fig, ax = plt.subplots(figsize=(7.0, 4.0), dpi=120)
    ax.set_title(f"{title} ({label})" if label else title)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    return fig, ax


def _save(fig: Figure, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_trajectories(world: WorldParams, trace: Trace, b: int, path: Path,
                      label: str = "") -> Path:
    """Trajectories: the whole engagement, and a close-up around the HVA."""
    end = int(trace.end_tick[b]) + 1
    fig, (wide, near) = plt.subplots(1, 2, figsize=(12.0, 5.5), dpi=120)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax in (wide, near):
        ax.plot(*trace.ship[:end, b].T, "k-", lw=2, label="HVA")
        ax.plot(*trace.honeypot[:end, b].T, ":", color="tab:green", label="honeypot centre")
        hp = Circle(
            tuple(trace.honeypot[end - 1, b]), world.honeypot_diameter_m / 2,
            color="tab:green", alpha=0.3, label="honeypot (final)",
        )
        ax.add_patch(hp)
        for i in range(trace.ft.shape[2]):
            c = colours[i % len(colours)]
            ax.plot(*trace.ft[:end, b, i].T, "-", color=c, lw=1.2, label=f"FT {i}")
            ax.plot(*trace.decoy[:end, b, i].T, "--", color=c, lw=0.8, label=f"decoy {i}")
            ax.plot(*trace.attacker[:end, b, i].T, "-.", color=c, lw=0.8,
                    label=f"attacker {i}")
        ax.set_aspect("equal", adjustable="box" if ax is near else "datalim")
        ax.set_xlabel("East (m)")
        ax.set_ylabel("North (m)")
        ax.grid(alpha=0.3)
    pts = np.concatenate([trace.ft[:end, b].reshape(-1, 2), trace.honeypot[:end, b],
                          trace.ship[:end, b]])
    lo, hi = pts.min(axis=0) - 150.0, pts.max(axis=0) + 150.0
    near.set_xlim(lo[0], hi[0])
    near.set_ylim(lo[1], hi[1])
    wide.set_title(f"scenario {world.scenario!r}, {label}: whole engagement" if label else
                   f"scenario {world.scenario!r}: whole engagement")
    gap = trace.ft[end - 1, b] - trace.honeypot[end - 1, b]
    lured = bool((np.hypot(gap[:, 0], gap[:, 1]) <= world.honeypot_diameter_m / 2).all())
    near.set_title("close-up: every FT lured into the honeypot" if lured else
                   "close-up around the HVA: not every FT reached the honeypot")
    handles, labels = near.get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=6, fontsize=7)
    fig.tight_layout(rect=(0.0, 0.1, 1.0, 1.0))
    fig.savefig(path)
    plt.close(fig)
    return path


def write_figures(world: WorldParams, trace: Trace, out: Path, b: int = 0,
                  label: str = "") -> list[Path]:
    """Write Figures 3–9, the regret diagnostic and ``series.csv`` of episode ``b`` into
    ``out``; ``label`` (the learning scheme) goes into every title."""
    out.mkdir(parents=True, exist_ok=True)
    end = int(trace.end_tick[b]) + 1
    time_s = trace.time_s[:end]
    n = trace.ft.shape[2]
    paths = [plot_trajectories(world, trace, b, out / f"{TRAJECTORY_FIGURE[world.scenario]}"
                               f"_trajectories_{world.scenario}.png", label)]

    fig, ax = _series_axes("Fig. 5: separation between each FT pair", "separation (m)", label)
    for j, k in itertools.combinations(range(n), 2):
        d = trace.ft[:end, b, j] - trace.ft[:end, b, k]
        ax.plot(time_s, np.hypot(d[:, 0], d[:, 1]), lw=1, label=f"FT {j}–{k}")
    ax.legend(fontsize=7, ncol=3)
    paths.append(_save(fig, out / "fig5_separation.png"))

    fig, ax = _series_axes("Fig. 6: range gate D per decoy", "D (m)", label)
    for i in range(n):
        ax.plot(time_s, trace.gate[:end, b, i], lw=1, label=f"decoy {i}")
    for sign in (-1, 1):
        ax.axhline(sign * world.gate_m, color="k", ls="--", lw=0.8)
    fov_any = trace.in_fov[:end, b].any(axis=-1)
    if fov_any.any():
        ax.axvspan(0.0, float(time_s[np.flatnonzero(fov_any)[-1]]), color="grey", alpha=0.12,
                   label="HVA in some FOV")
    ax.legend(fontsize=7)
    paths.append(_save(fig, out / "fig6_range_gate.png"))

    fig, ax = _series_axes("Fig. 7: miss distance per decoy", "miss distance (m)", label)
    for i in range(n):
        ax.plot(time_s, trace.miss[:end, b, i], lw=1, label=f"decoy {i}")
    ax.axhline(100.0, color="r", ls="--", lw=0.8, label="satisfaction threshold")
    ax.legend(fontsize=7)
    paths.append(_save(fig, out / "fig7_miss_distance.png"))

    fig, ax = _series_axes("Fig. 8: reward per decoy (eq. 2)", "reward U", label)
    for i in range(n):
        ax.plot(time_s, trace.reward[:end, b, i], lw=1, label=f"decoy {i}")
    ax.legend(fontsize=7)
    paths.append(_save(fig, out / "fig8_reward.png"))

    fig, ax = _series_axes("Theorem 1: largest average regret", "max_θ∈A [R̄(θ)]⁺ (m)", label)
    regret = trace.max_avg_regret[:end, b]
    for i in range(n):
        ax.plot(time_s, np.where(regret[:, i] > 0.0, regret[:, i], np.nan), lw=1,
                label=f"decoy {i}")
    top = float(np.nanmax(np.where(regret > 0.0, regret, np.nan), initial=0.0))
    if top > 0.0:  # log axis, six decades: the theorem is about the approach to zero
        ax.set_yscale("log")
        ax.set_ylim(top * 1e-6, top * 2.0)
    ax.legend(fontsize=7)
    paths.append(_save(fig, out / "regret_convergence.png"))

    series = out / "series.csv"
    write_atomic(series, csv_text(TRACE_COLUMNS, trace_rows(trace, b)))
    paths.append(series)
    return paths
