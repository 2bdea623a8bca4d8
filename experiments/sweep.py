"""``decoynet sweep FILE.toml``: a grid of multi-process runs, resumable, one results table.

A sweep file::

    seeds = 3                 # episodes per cell, seeded first_seed, first_seed + 1, ...
    first_seed = 0
    agents_per_process = 1

    [base]                    # an experiment config, as for `decoynet run --config`
    world = { n_agents = 4 }

    [grid]                    # dotted config fields and the values they take
    "network.topology.name" = ["complete", "ring", "line"]
    "network.faults.default.drop_p" = [0.0, 0.5, 0.9]

Every cell of the grid (the product of the lists) runs as world + decoy processes over
Zenoh. Each finished cell appends its rows (one per episode) to ``results.csv`` in the
output folder, so that an interrupted sweep, run again, skips what it finished.
"""

from __future__ import annotations

import csv
import itertools
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from comms import loop as event_loop
from experiments.config import build_config, format_validation_error, read_toml, set_dotted
from experiments.errors import ConfigError
from experiments.inprocess import run_inprocess
from experiments.metrics import episode_metrics
from experiments.processes import LAUNCHER_LOOP, LaunchOptions, launch

METRICS = ("reached", "time_to_honeypot_s", "worst_case_miss_m", "max_separation_m",
           "closest_approach_m")
LINKS = ("sent", "delivered", "dropped", "duplicated", "delayed")


class SweepSpec(BaseModel):
    """A validated sweep file."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    seeds: int = Field(3, ge=1, le=10_000, description="episodes per cell")
    first_seed: int = Field(0, ge=0)
    agents_per_process: int = Field(1, ge=1)
    mode: Literal["processes", "inprocess"] = Field(
        "processes", description="world + decoy processes over Zenoh, or the in-process "
        "runner (seeds vectorised; for grids of world and learner settings, no network)")
    base: dict[str, Any] = Field(default_factory=dict)
    grid: dict[str, list[Any]] = Field(default_factory=dict)

    def cells(self) -> list[dict[str, Any]]:
        """Every combination of the grid's values, as dotted overrides."""
        keys = list(self.grid)
        return [dict(zip(keys, values, strict=True))
                for values in itertools.product(*(self.grid[k] for k in keys))]


def load_sweep(path: Path) -> SweepSpec:
    """Read and validate a sweep file; every cell's config is checked before any runs."""
    data = read_toml(path, "sweep")
    try:
        spec = SweepSpec.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(exc, str(path))) from exc
    for key, values in spec.grid.items():
        if not values:
            raise ConfigError(f"{path}: grid.{key} has no values")
    for cell in spec.cells():
        cell_config(spec, cell, str(path))
    return spec


def cell_config(spec: SweepSpec, cell: dict[str, Any], source: str = "sweep") -> Any:
    """The experiment config of one cell."""
    data = json.loads(json.dumps(spec.base))
    for key, value in cell.items():
        set_dotted(data, key, value)
    data["seed"] = spec.first_seed
    data["episodes"] = spec.seeds
    return build_config(data, f"{source} cell {cell}")


def cell_id(cell: dict[str, Any]) -> str:
    """A stable text key of a cell."""
    return json.dumps(cell, sort_keys=True)


def _done_cells(path: Path) -> set[str]:
    if not path.exists():
        return set()
    with path.open(encoding="utf-8", newline="") as fh:
        return {row["cell"] for row in csv.DictReader(fh)}


def run_sweep(spec: SweepSpec, out: Path,
              progress: Callable[[str], None] | None = None) -> Path:
    """Run every unfinished cell; return the results table's path."""

    out.mkdir(parents=True, exist_ok=True)
    results = out / "results.csv"
    done = _done_cells(results)
    cells = spec.cells()
    todo = [c for c in cells if cell_id(c) not in done]
    columns = ["cell", *spec.grid, "seed", *METRICS, *(f"links_{k}" for k in LINKS),
               "late_actions", "wall_s"]
    new_file = not results.exists()
    t_start = time.monotonic()
    say = progress or (lambda m: print(m, file=sys.stderr))
    if done:
        say(f"resuming: {len(cells) - len(todo)} of {len(cells)} cells already done")
    with results.open("a", encoding="utf-8", newline="") as fh:
        writer = csv.writer(fh, lineterminator="\n")
        if new_file:
            writer.writerow(columns)
        for k, cell in enumerate(todo):
            cfg = cell_config(spec, cell)
            name = "cell-" + "-".join(str(v) for v in cell.values()).replace("/", "_")
            t0 = time.monotonic()
            links: dict[str, Any] = {}
            late: list[Any] = []
            if spec.mode == "inprocess":
                seeds = list(range(spec.first_seed, spec.first_seed + spec.seeds))
                episodes = episode_metrics(cfg.world, run_inprocess(cfg.world, cfg.learner,
                                                                    seeds))
            else:
                opts = LaunchOptions(out=out / "runs" / name,
                                     agents_per_process=spec.agents_per_process)
                result = event_loop.run(launch(cfg, opts), loop=LAUNCHER_LOOP)
                episodes = result.episodes
                links = result.world.get("links", {})
                late = [e.get("late_actions", 0) for e in result.world.get("episodes", [])]
            wall = time.monotonic() - t0
            for e, m in enumerate(episodes):
                d = m.as_dict()
                writer.writerow([cell_id(cell), *cell.values(), spec.first_seed + e,
                                 *(d[x] if d[x] is not None else "" for x in METRICS),
                                 *(links.get(x, 0) for x in LINKS),
                                 late[e] if e < len(late) else "", round(wall, 3)])
            fh.flush()
            elapsed = time.monotonic() - t_start
            eta = elapsed / (k + 1) * (len(todo) - k - 1)
            reached = sum(m.reached for m in episodes)
            finished = len(cells) - len(todo) + k + 1
            bar = "#" * round(20 * finished / len(cells))
            say(f"[{bar:<20}] {finished}/{len(cells)} {_short(cell)}: reached "
                f"{reached}/{len(episodes)} in {wall:.1f} s (ETA {eta / 60:.1f} min)")
    return results


def _short(cell: dict[str, Any]) -> str:
    return " ".join(f"{k.rsplit('.', 1)[-1]}={v}" for k, v in cell.items())


def plot_sweep(results: Path, out: Path) -> list[Path]:
    """Success rate and Table 1's metrics against each grid dimension (PNG)."""
    import matplotlib as mpl

    mpl.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    with results.open(encoding="utf-8", newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        return []
    dims = [c for c in rows[0] if c not in ("cell", "seed", *METRICS, "late_actions",
                                              "wall_s") and not c.startswith("links_")]
    panels = (("reached", "success rate"), ("time_to_honeypot_s", "time to honeypot (s)"),
              ("worst_case_miss_m", "worst-case miss (m)"),
              ("max_separation_m", "max separation (m)"))
    paths = []
    for dim in dims:
        others = [d for d in dims if d != dim]
        group = others[0] if others else None
        xs = sorted({r[dim] for r in rows}, key=_order)
        fig, axes = plt.subplots(1, 4, figsize=(16, 3.8), dpi=110)
        for ax, (metric, label) in zip(axes, panels, strict=True):
            for g in sorted({r[group] for r in rows} if group else {""}, key=_order):
                ys = []
                for x in xs:
                    sel = [r for r in rows if r[dim] == x and (not group or r[group] == g)]
                    vals = [v for v in (_num(r[metric]) for r in sel) if v is not None]
                    ys.append(float(np.mean(vals)) if vals else np.nan)
                ax.plot(range(len(xs)), ys, "o-", label=f"{group.rsplit('.', 1)[-1]}={g}"
                        if group else None)
            ax.set_xticks(range(len(xs)), xs, rotation=30)
            ax.set_xlabel(dim.rsplit(".", 1)[-1])
            ax.set_title(label)
            ax.grid(alpha=0.3)
        if group:
            axes[0].legend(fontsize=7)
        fig.suptitle(f"honeypot ambush vs {dim} (mean over seeds and the other dimensions)")
        fig.tight_layout()
        path = out / f"sweep_{dim.rsplit('.', 1)[-1]}.png"
        fig.savefig(path)
        plt.close(fig)
        paths.append(path)
    return paths


def _num(text: str) -> float | None:
    if text in ("", "None"):
        return None
    if text in ("True", "False"):
        return float(text == "True")
    return float(text)


def _order(text: str) -> tuple[int, float | str]:
    try:
        return (0, float(text))
    except ValueError:
        return (1, text)
