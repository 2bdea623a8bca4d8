"""Sweeps on a Dask cluster: the same table as the local executor, a killed worker loses
nothing, a failed cell is reported and the others finish."""

from __future__ import annotations

import operator
import os
import signal
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from experiments.cli import main
from experiments.errors import ExperimentError
from experiments.executors import DaskExecutor, LocalExecutor, Outcome
from experiments.sweep import load_sweep, run_sweep

distributed = pytest.importorskip("distributed")

IN_PROCESS = """
mode = "inprocess"
seeds = {seeds}
[grid]
"world.attack_bearing_deg" = [{bearings}]
"""

PROCESSES = """
seeds = 2
first_seed = 3
agents_per_process = 2
[base]
world = { max_time_s = 1.5 }
[grid]
"network.faults.default.drop_p" = [0.0, 0.5]
"network.topology.name" = ["complete", "ring"]
"""


@pytest.fixture
def cluster() -> Iterator[Any]:
    """A local Dask cluster of two worker processes."""
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as c:
        yield c


def _table(path: Path) -> pd.DataFrame:
    """results.csv without its wall times (the only column that timing decides)."""
    return pd.read_csv(path).drop(columns=["wall_s"])


def _same_table_under_both_executors(tmp_path: Path, text: str) -> None:
    spec = tmp_path / "s.toml"
    spec.write_text(text)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "local")]) == 0
    assert main(["sweep", str(spec), "--out", str(tmp_path / "dask"), "--executor", "dask",
                 "--workers", "2"]) == 0
    local, dask = _table(tmp_path / "local" / "results.csv"), _table(
        tmp_path / "dask" / "results.csv")
    pd.testing.assert_frame_equal(local, dask)
    assert sorted(p.name for p in (tmp_path / "dask").glob("*.png")) == sorted(
        p.name for p in (tmp_path / "local").glob("*.png"))


@pytest.mark.timeout(180)
def test_an_in_process_sweep_on_dask_equals_the_local_one(tmp_path: Path) -> None:
    _same_table_under_both_executors(
        tmp_path, IN_PROCESS.format(seeds=3, bearings="90.0, 180.0, 225.0, 270.0"))


@pytest.mark.slow
@pytest.mark.timeout(240)
def test_a_multi_process_sweep_on_dask_equals_the_local_one(tmp_path: Path) -> None:
    _same_table_under_both_executors(tmp_path, PROCESSES)
    df = _table(tmp_path / "dask" / "results.csv")
    assert len(df) == 8
    assert (df[df["network.faults.default.drop_p"] == 0.5]["links_dropped"] > 0).all()


@pytest.mark.timeout(180)
def test_a_killed_worker_loses_nothing(tmp_path: Path, cluster: Any) -> None:
    spec_path = tmp_path / "s.toml"
    bearings = ", ".join(f"{b:.1f}" for b in range(180, 270, 15))
    spec_path.write_text(IN_PROCESS.format(seeds=40, bearings=bearings))
    spec = load_sweep(spec_path)
    killed: list[int] = []
    with distributed.Client(cluster) as client:
        def kill_a_busy_worker(line: str) -> None:
            if killed:
                return
            busy = [addr for addr, keys in client.processing().items() if keys]
            pids = client.run(os.getpid)
            killed.append(pids[busy[0]])
            os.kill(killed[0], signal.SIGKILL)

        report = run_sweep(spec, tmp_path / "out", progress=kill_a_busy_worker,
                           runner=DaskExecutor(cluster.scheduler_address))
    assert killed and report.retried >= 1
    assert report.ran == 6 and not report.failed
    df = pd.read_csv(tmp_path / "out" / "results.csv")
    assert len(df) == 6 * 40
    assert not df.duplicated(["world.attack_bearing_deg", "seed"]).any()


def _outcomes(runner: Any) -> list[Outcome]:
    jobs = [(1.0, 1.0), (1.0, 0.0), (4.0, 2.0)]
    with runner as ex:
        return sorted(ex.map(operator.truediv, jobs), key=lambda o: o.index)


def test_a_failed_job_is_reported_and_the_others_finish(cluster: Any) -> None:
    for outcomes in (_outcomes(LocalExecutor()),
                     _outcomes(DaskExecutor(cluster.scheduler_address))):
        assert [o.value for o in outcomes] == [1.0, None, 2.0]
        assert outcomes[1].error is not None and "ZeroDivisionError" in outcomes[1].error


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_a_crashed_cell_is_reported_with_its_error(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    # A cell that is valid but fails as it runs: its world gives up on decoy processes
    # that cannot start within a millisecond.
    spec = tmp_path / "s.toml"
    spec.write_text('seeds = 1\nmode = "processes"\n[base]\nworld = { max_time_s = 1.0 }\n'
                    '[grid]\n"runtime.ready_timeout_s" = [60.0, 0.001]\n')
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err
    assert "'runtime.ready_timeout_s': 0.001" in err and "ready" in err
    df = pd.read_csv(tmp_path / "o" / "results.csv")
    assert list(df["runtime.ready_timeout_s"]) == [60.0]


def test_dask_without_distributed_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    import experiments.executors as executors

    def missing() -> Any:
        raise ImportError("No module named 'distributed'")

    monkeypatch.setattr(executors, "_distributed", missing)
    with pytest.raises(ExperimentError, match=r"decoynet\[dask\]"):
        DaskExecutor().__enter__()
