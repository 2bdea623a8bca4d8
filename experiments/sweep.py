"""``decoynet sweep FILE.toml``: a grid of runs, resumable, one results table.

A sweep file::

    seeds = 3                 # episodes per cell, seeded first_seed, first_seed + 1, ...
    first_seed = 0
    agents_per_process = 1
    executor = "local"        # or "dask": each cell one task on a Dask cluster
    # scheduler = "tcp://10.0.0.5:8786"   # dask: an existing cluster (default: a local one)
    # workers = 2                         # dask: processes of the local cluster

    [base]                    # an experiment config, as for `decoynet run --config`
    world = { n_agents = 4 }

    [grid]                    # dotted config fields and the values they take
    "network.topology.name" = ["complete", "ring", "line"]
    "network.faults.default.drop_p" = [0.0, 0.5, 0.9]
    # scheme = ["rm_rho_1_over_t", "rm_rho_0.95"]     # Table 1's schemes, as a dimension
    # "world.sensing_sigma_m+world.sensing_sigma_deg" = [[0, 0], [5, 0.1]]  # varied together

Every cell of the grid (the product of the lists) runs as world + agent processes over
Zenoh (``mode = "processes"``), as the same world and agents in one process over the
in-memory transport (``"memory"``: the same network and faults, no Zenoh), or, on the
paper's network, in process without messages (``"inprocess"``: a scenario's batch runner where
it has one, :attr:`~experiments.scenarios.Scenario.batch`, the honeypot's vectorised;
any other in lock-step, :func:`~experiments.replay.
play_lockstep`).
Each finished cell appends its rows (one
per episode) to ``results.csv`` with the hash of its resolved configuration, so that an
interrupted sweep, run again, skips the cells it finished with the same configuration,
and runs again those whose configuration changed. Once every cell is done, the table is
rewritten in grid order: the same sweep gives the same rows under every executor.
"""

from __future__ import annotations

import csv
import hashlib
import itertools
import json
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from comms import loop as event_loop
from comms.messages import LINK_COUNTS
from experiments.config import (
    DEFAULT_SCENARIO,
    ExperimentConfig,
    build_config,
    format_validation_error,
    read_toml,
    set_dotted,
)
from experiments.errors import ConfigError
from experiments.executors import Executor, ExecutorName, executor
from experiments.processes import LAUNCHER_LOOP, LaunchOptions, launch, run_in_memory
from experiments.records import csv_text, write_atomic
from experiments.replay import play_lockstep
from experiments.scenarios import resolve

#: Columns of results.csv that are neither a grid dimension nor a metric.
BOOKKEEPING = ("cell", "config_hash", "seed", "late_actions", "wall_s")

#: A grid key that is one of the scenario's schemes (:attr:`~experiments.scenarios.Scenario.
#: schemes`: the honeypot's are Table 1's), not a field.
SCHEME = "scheme"

#: Joins the fields of a grid key that varies them together: ``"a+b" = [[a1, b1], ...]``.
COUPLED = "+"
Mode = Literal["processes", "memory", "inprocess"]


class SweepSpec(BaseModel):
    """A validated sweep file."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    seeds: int = Field(3, ge=1, le=10_000, description="episodes per cell")
    first_seed: int = Field(0, ge=0)
    agents_per_process: int = Field(1, ge=1)
    mode: Mode = Field(
        "processes", description="world + agent processes over Zenoh; the same in one "
        "process over the in-memory transport (memory); or in process without messages, on "
        "the paper's network only (inprocess: the scenario's batch runner, the honeypot's "
        "seeds in one vectorised batch; without one, lock-step)")
    executor: ExecutorName = Field(
        "local", description="run the cells one after another here, or as Dask tasks")
    scheduler: str | None = Field(
        None, description="dask: a scheduler address, tcp://HOST:8786 (None: a local cluster)")
    workers: int = Field(2, ge=1, le=4096, description="dask: local cluster processes")
    base: dict[str, Any] = Field(default_factory=dict)
    grid: dict[str, list[Any]] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _scheduler_needs_dask(self) -> SweepSpec:
        if self.scheduler is not None and self.executor != "dask":
            raise ValueError("scheduler is for executor = \"dask\"")
        return self

    @property
    def dimensions(self) -> list[tuple[str, ...]]:
        """The grid's dimensions, each the fields it sets (several, for ``"a+b"``)."""
        return [tuple(key.split(COUPLED)) for key in self.grid]

    @property
    def fields(self) -> list[str]:
        """Every field the grid sets, in order: the columns of its cells."""
        return [f for dim in self.dimensions for f in dim]

    def cells(self) -> list[dict[str, Any]]:
        """Every combination of the grid's values, as dotted overrides (and ``scheme``)."""
        choices = [[_coupled(dim, v) for v in self.grid[key]]
                   for key, dim in zip(self.grid, self.dimensions, strict=True)]
        return [{k: v for part in parts for k, v in part.items()}
                for parts in itertools.product(*choices)]

    @property
    def scenario(self) -> str:
        """The name of the scenario every cell runs (set in ``[base]``)."""
        return str(self.base.get("scenario", DEFAULT_SCENARIO))

    @property
    def metrics(self) -> tuple[str, ...]:
        """The scenario's metrics, one column each."""
        return resolve(self.scenario).metric_names

    @property
    def columns(self) -> list[str]:
        """The header of results.csv."""
        return ["cell", "config_hash", *self.fields, "seed", *self.metrics,
                *(f"links_{k}" for k in LINK_COUNTS), "late_actions", "wall_s"]


def load_sweep(path: Path, **overrides: Any) -> SweepSpec:
    """Read and validate a sweep file (``overrides``: fields set on the command line);
    every cell's config is checked before any runs."""
    data = read_toml(path, "sweep")
    data.update({k: v for k, v in overrides.items() if v is not None})
    try:
        spec = SweepSpec.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(exc, str(path))) from exc
    for key, values in spec.grid.items():
        if not values:
            raise ConfigError(f"{path}: grid.{key} has no values")
        parts = key.split(COUPLED)
        bad = [v for v in values if len(parts) > 1 and (
            not isinstance(v, list) or len(v) != len(parts))]
        if bad:
            raise ConfigError(f"{path}: grid.{key} varies {len(parts)} fields together: each "
                              f"value is a list of {len(parts)} (got {bad[0]!r})")
    for cell in spec.cells():
        cfg = cell_config(spec, cell, str(path))
        if spec.mode == "inprocess" and not cfg.network.ideal:
            raise ConfigError(f"{path}: cell {cell}: mode \"inprocess\" runs on the paper's "
                              "network only; use mode = \"memory\"")
        if cfg.scenario != spec.scenario:
            raise ConfigError(f"{path}: cell {cell}: the scenario is set in [base]")
    return spec


def cell_config(spec: SweepSpec, cell: dict[str, Any], source: str = "sweep"
                ) -> ExperimentConfig:
    """The experiment config of one cell (a ``scheme`` in it applied last)."""
    data = json.loads(json.dumps(spec.base))
    for key, value in cell.items():
        if key != SCHEME:
            set_dotted(data, key, value)
    data["seed"] = spec.first_seed
    data["episodes"] = spec.seeds
    cfg = build_config(data, f"{source} cell {cell}")
    return cfg.with_scheme(cell[SCHEME]) if SCHEME in cell else cfg


def _coupled(fields: tuple[str, ...], value: Any) -> dict[str, Any]:
    """One value of a grid dimension as the overrides it makes."""
    return {fields[0]: value} if len(fields) == 1 else dict(zip(fields, value, strict=True))


def cell_id(cell: dict[str, Any]) -> str:
    """A stable text key of a cell."""
    return json.dumps(cell, sort_keys=True)


def config_hash(spec: SweepSpec, cell: dict[str, Any]) -> str:
    """A digest of everything that decides a cell's results: its resolved configuration
    (base and cell, every field, defaults included) and how it runs."""
    doc = {"config": cell_config(spec, cell).model_dump(mode="json"), "mode": spec.mode}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:16]


def run_cell(spec: SweepSpec, cell: dict[str, Any], out: Path) -> list[list[str]]:
    """Run one cell here and return its rows of results.csv (one per episode).

    A multi-process cell starts its world and decoy processes on this host, on loopback,
    with a run id and a port of its own, so cells never hear each other.
    """
    cfg = cell_config(spec, cell)
    t0 = time.monotonic()
    links: dict[str, Any] = {}
    late: list[Any] = []
    batch = cfg.plugin.batch
    if spec.mode == "inprocess" and batch is not None:
        episodes = batch(cfg.world, cfg.learner,
                         list(range(spec.first_seed, spec.first_seed + spec.seeds)))
    elif spec.mode == "inprocess":
        with tempfile.TemporaryDirectory() as tmp:
            episodes = play_lockstep(cfg, Path(tmp))
    else:
        name = "cell-" + "-".join(str(v) for v in cell.values()).replace("/", "_")
        where = out / "runs" / name
        job = (run_in_memory(cfg, where, agents_per_process=spec.agents_per_process)
               if spec.mode == "memory" else
               launch(cfg, LaunchOptions(out=where, agents_per_process=spec.agents_per_process)))
        result = event_loop.run(job, loop=LAUNCHER_LOOP)
        episodes = result.episodes
        links = result.world.get("links") or {}
        late = [e.get("late_actions", 0) for e in result.world.get("episodes", [])]
    wall = round(time.monotonic() - t0, 3)
    rows = []
    for e, d in enumerate(episodes):
        rows.append([cell_id(cell), config_hash(spec, cell), *cell.values(),
                     spec.first_seed + e, *(d.get(x) for x in spec.metrics),
                     *(links.get(x, 0) for x in LINK_COUNTS),
                     late[e] if e < len(late) else None, wall])
    return [["" if v is None else str(v) for v in row] for row in rows]


@dataclass
class SweepReport:
    """What a sweep did: where its table is, what it ran, reused, retried, lost."""

    results: Path
    cells: int
    ran: int = 0
    reused: int = 0
    retried: int = 0
    failed: list[tuple[dict[str, Any], str]] = field(default_factory=list)


def _finished(results: Path, spec: SweepSpec) -> tuple[dict[str, list[list[str]]], int]:
    """The rows of results.csv by config hash, for the cells finished with every seed;
    and how many rows the file holds in all."""
    if not results.exists():
        return {}, 0
    with results.open(encoding="utf-8", newline="") as fh:
        reader = csv.reader(fh)
        header = next(reader, [])
        table = list(reader)
    if header != spec.columns:
        return {}, len(table)  # another grid: nothing to reuse
    by_hash: dict[str, list[list[str]]] = {}
    for row in table:
        by_hash.setdefault(row[1], []).append(row)
    return {h: rows for h, rows in by_hash.items() if len(rows) == spec.seeds}, len(table)


def _write_table(results: Path, spec: SweepSpec, hashes: list[str],
                 rows: dict[str, list[list[str]]]) -> None:
    """results.csv in grid order, each cell's rows by seed."""
    ordered = [r for h in hashes for r in sorted(rows.get(h, []), key=lambda r: int(r[
        spec.columns.index("seed")]))]
    write_atomic(results, csv_text(spec.columns, ordered))


def run_sweep(spec: SweepSpec, out: Path, progress: Callable[[str], None] | None = None,
              runner: Executor | None = None) -> SweepReport:
    """Run every cell not already finished with the same configuration.

    Args:
        spec: the sweep.
        out: its folder (results.csv, plots, the run directories of multi-process cells).
        progress: where progress lines go (default stderr).
        runner: the executor (default: the one the spec names).
    """
    out = out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    results = out / "results.csv"
    cells = spec.cells()
    hashes = [config_hash(spec, c) for c in cells]
    finished, old_rows = _finished(results, spec)
    rows = {h: r for h, r in finished.items() if h in hashes}
    todo = [k for k, h in enumerate(hashes) if h not in rows]
    report = SweepReport(results=results, cells=len(cells), reused=len(cells) - len(todo))
    say = progress or (lambda m: print(m, file=sys.stderr))
    if report.reused:
        say(f"resuming: {report.reused} of {len(cells)} cells already done with the same "
            "configuration")
    stale = old_rows - sum(len(r) for r in rows.values())
    if stale:
        kept = results.with_name("results.stale.csv")
        results.replace(kept)
        say(f"{stale} rows of {results} are of another configuration (or an unfinished "
            f"cell): moved to {kept.name}, and their cells run again")
    _write_table(results, spec, hashes, rows)
    t_start = time.monotonic()
    with (runner or executor(spec.executor, spec.scheduler, spec.workers)) as ex, \
            results.open("a", encoding="utf-8", newline="") as fh:
        writer = csv.writer(fh, lineterminator="\n")
        jobs = [(spec, cells[k], out) for k in todo]
        for done, outcome in enumerate(ex.map(run_cell, jobs), start=1):
            k = todo[outcome.index]
            report.retried += outcome.retried
            if outcome.error is not None:
                report.failed.append((cells[k], outcome.error))
                say(f"cell {_short(cells[k])} failed: {outcome.error}")
            else:
                rows[hashes[k]] = outcome.value
                writer.writerows(outcome.value)
                fh.flush()
                report.ran += 1
            say(_progress_line(spec, cells[k], outcome.value, report, done, len(todo),
                               time.monotonic() - t_start, outcome.retried))
    _write_table(results, spec, hashes, rows)
    return report


def _progress_line(spec: SweepSpec, cell: dict[str, Any], rows: list[list[str]] | None,
                   report: SweepReport, done: int, todo: int, elapsed_s: float,
                   retried: bool) -> str:
    finished = report.reused + done
    bar = "#" * round(20 * finished / max(report.cells, 1))
    eta = elapsed_s / done * (todo - done)
    what = "failed" if rows is None else f"{len(rows)} episodes"
    if rows and spec.metrics:  # the scenario's first metric, averaged over the episodes
        values = [_num(r[spec.columns.index(spec.metrics[0])]) for r in rows]
        known = [v for v in values if v is not None]
        if known:
            what += f", {spec.metrics[0]} {sum(known) / len(known):.4g}"
    again = ", retried on another worker" if retried else ""
    return (f"[{bar:<20}] {finished}/{report.cells} {_short(cell)}: {what}{again} "
            f"(ETA {eta / 60:.1f} min)")


def _short(cell: dict[str, Any]) -> str:
    return " ".join(f"{k.rsplit('.', 1)[-1]}={v}" for k, v in cell.items())


def plot_sweep(spec: SweepSpec, results: Path, out: Path) -> list[Path]:
    """The scenario's first four metrics that vary, against each grid dimension (PNG)."""
    import matplotlib as mpl

    mpl.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    with results.open(encoding="utf-8", newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        return []
    dims = [d for d in spec.dimensions if all(f in rows[0] for f in d)]
    varying = [m for m in spec.metrics if m in rows[0] and len({r[m] for r in rows}) > 1]
    scenario = spec.scenario
    titles = resolve(scenario).metric_titles
    panels = [(m, titles.get(m, m)) for m in varying[:4]]
    if not panels:
        return []
    paths = []
    for dim in dims:
        others = [d for d in dims if d != dim]
        group = others[0] if others else None
        xs = sorted({_at(r, dim) for r in rows}, key=_orders)
        fig, axes = plt.subplots(1, len(panels), figsize=(4 * len(panels), 3.8), dpi=110,
                                 squeeze=False)
        axes = axes[0]
        for ax, (metric, label) in zip(axes, panels, strict=True):
            for g in sorted({_at(r, group) for r in rows} if group else {()}, key=_orders):
                ys = []
                for x in xs:
                    sel = [r for r in rows if _at(r, dim) == x and (
                        not group or _at(r, group) == g)]
                    vals = [v for v in (_num(r[metric]) for r in sel) if v is not None]
                    ys.append(float(np.mean(vals)) if vals else np.nan)
                ax.plot(range(len(xs)), ys, "o-", label=f"{_name(group)}={'/'.join(g)}"
                        if group else None)
            ax.set_xticks(range(len(xs)), ["/".join(x) for x in xs], rotation=30)
            ax.set_xlabel(_name(dim))
            ax.set_title(label)
            ax.grid(alpha=0.3)
        if group:
            axes[0].legend(fontsize=7)
        fig.suptitle(f"{scenario} vs {'/'.join(dim)} (mean over seeds and the other "
                     f"dimensions)")
        fig.tight_layout()
        path = out / f"sweep_{'_'.join(d.rsplit('.', 1)[-1] for d in dim)}.png"
        fig.savefig(path)
        plt.close(fig)
        paths.append(path)
    return paths


def _at(row: dict[str, str], dim: tuple[str, ...]) -> tuple[str, ...]:
    """A results row's value of a dimension."""
    return tuple(row[f] for f in dim)


def _name(dim: tuple[str, ...]) -> str:
    """A dimension's short name: its fields' last parts."""
    return "/".join(f.rsplit(".", 1)[-1] for f in dim)


def _orders(values: tuple[str, ...]) -> tuple[tuple[int, float | str], ...]:
    return tuple(_order(v) for v in values)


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
