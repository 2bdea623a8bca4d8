"""The Python API: a config or overrides in, the run directory and its results out; a
sweep's table as a DataFrame; from a script and from inside a running event loop (a
notebook's)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from experiments.api import config, run, sweep
from experiments.errors import ConfigError

NULL = {"scenario": "null", "episodes": 2, "world": {"ticks": 40}}


def test_a_run_in_process_gives_its_directory_and_results(tmp_path: Path) -> None:
    result = run(NULL, {"world.ticks": 30}, out=tmp_path / "run", inprocess=True)
    assert result.complete and result.out == tmp_path / "run"
    assert [(e["episode"], e["ticks"]) for e in result.episodes] == [(0, 30), (1, 30)]
    assert json.loads((tmp_path / "run" / "run.json").read_text())["status"] == "complete"
    assert (tmp_path / "run" / "trace.csv").exists()


@pytest.mark.slow
def test_a_run_over_zenoh_from_a_config_file(tmp_path: Path) -> None:
    path = tmp_path / "null.toml"
    path.write_text('scenario = "null"\n[world]\nticks = 25\n')
    result = run(path, out=tmp_path / "run")
    assert result.complete and [e["ticks"] for e in result.episodes] == [25]


async def test_a_run_from_inside_a_running_event_loop(tmp_path: Path) -> None:
    result = run(NULL, out=tmp_path / "run", inprocess=True)  # as in a notebook's cell
    assert result.complete and len(result.episodes) == 2


def test_a_wrong_override_names_the_field() -> None:
    with pytest.raises(ConfigError, match=r"world\.tiks"):
        config(NULL, {"world.tiks": 3})
    assert config(config(NULL), {"seed": 4}).seed == 4


def test_a_sweep_gives_its_table(tmp_path: Path) -> None:
    spec = tmp_path / "s.toml"
    spec.write_text('mode = "memory"\nseeds = 2\n[base]\nscenario = "null"\n'
                    '[base.world]\nticks = 20\n[grid]\n"world.n_agents" = [2, 3]\n')
    table = sweep(spec, out=tmp_path / "sweep", plots=False)
    assert sorted(table["world.n_agents"].unique()) == [2, 3]
    assert len(table) == 4, table
