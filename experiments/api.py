"""decoynet from a script or a notebook: run a scenario, run a sweep.

::

    from experiments.api import run, sweep

    result = run({"scenario": "null", "world": {"ticks": 50}}, out="runs/null")
    result.out, result.complete, result.episodes
    table = sweep("experiments/bearing_sweep.toml", out="runs/bearing")  # a DataFrame

Both block until done, also where an event loop already runs (a notebook's): the work then
runs on a loop of its own in a worker thread. A run's processes and records are those of
``decoynet run``; a sweep's, those of ``decoynet sweep``.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import json
from collections.abc import Callable, Coroutine, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

from comms import loop as event_loop
from experiments.config import ExperimentConfig, build_config, load_config, set_dotted
from experiments.errors import ExperimentError
from experiments.processes import (
    LAUNCHER_LOOP,
    LaunchOptions,
    LaunchResult,
    launch,
    new_run_id,
    run_in_memory,
)

if TYPE_CHECKING:
    import pandas as pd

T = TypeVar("T")

#: What :func:`run` takes as a configuration: a config, its mapping (as a TOML file's), a
#: TOML file, or None for the defaults.
ConfigLike = ExperimentConfig | Mapping[str, Any] | str | Path | None


def config(base: ConfigLike = None, overrides: Mapping[str, Any] | None = None
           ) -> ExperimentConfig:
    """``base`` with ``overrides`` (dotted fields, as ``--set`` takes them: ``{"world.
    n_agents": 8}``) applied, validated; raises :class:`~experiments.errors.ConfigError`
    naming a wrong field."""
    if base is None or isinstance(base, str | Path):
        return load_config(None if base is None else Path(base), dict(overrides or {}))
    data = (base.model_dump(mode="json") if isinstance(base, ExperimentConfig)
            else json.loads(json.dumps(dict(base))))
    for dotted, value in (overrides or {}).items():
        set_dotted(data, dotted, value)
    return build_config(data, "the config given to run()")


def run(base: ConfigLike = None, overrides: Mapping[str, Any] | None = None, *,
        out: str | Path | None = None, inprocess: bool = False,
        agents_per_process: int = 1) -> LaunchResult:
    """Run one experiment: the world and agent processes over Zenoh on loopback, or
    (``inprocess``) the same nodes in this process over the in-memory transport. Returns
    the run directory (``out``, default ``runs/<run id>``), whether the run completed, its
    per-episode results and the world's report."""
    cfg = config(base, overrides)
    where = Path(out) if out is not None else Path("runs") / new_run_id()
    if inprocess:
        return _blocking(lambda: run_in_memory(cfg, where, agents_per_process=agents_per_process),
                         event_loop.chosen(paces_real_time=cfg.runtime.realtime))
    return _blocking(lambda: launch(cfg, LaunchOptions(
        out=where, agents_per_process=agents_per_process)), LAUNCHER_LOOP)


def sweep(path: str | Path, out: str | Path | None = None, executor: str | None = None,
          plots: bool = True) -> pd.DataFrame:
    """Run the sweep file ``path`` (its cells here, or on Dask with ``executor="dask"``)
    into ``out`` (default ``runs/sweep-<name>``), draw its plots, and return its
    ``results.csv`` as a DataFrame. A sweep run again into the same ``out`` skips the
    cells it finished; a cell that failed raises :class:`~experiments.errors.
    ExperimentError` once the others are done (a rerun tries it again)."""
    import pandas as pd

    from experiments.sweep import load_sweep, plot_sweep, run_sweep

    file = Path(path)
    spec = load_sweep(file, executor=executor)
    where = Path(out) if out is not None else Path("runs") / f"sweep-{file.stem}"
    report = run_sweep(spec, where)
    if plots:
        plot_sweep(spec, report.results, where)
    if report.failed:
        raise ExperimentError(f"{len(report.failed)} cell(s) of {file} failed, their rows "
                              f"are missing from {report.results}: {report.failed[0][1]}")
    return pd.read_csv(report.results)


def _blocking(job: Callable[[], Coroutine[Any, Any, T]], loop: event_loop.EventLoop) -> T:
    """Run the coroutine ``job`` makes to its end, on ``loop``: in this thread, or in a
    worker thread where this one already runs an event loop."""
    try:
        asyncio.get_running_loop()
    except RuntimeError:
        return event_loop.run(job(), loop=loop)
    with concurrent.futures.ThreadPoolExecutor(1) as pool:
        return pool.submit(lambda: event_loop.run(job(), loop=loop)).result()
