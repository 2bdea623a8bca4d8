"""Sweeps: every cell runs as processes, results land in one table, a rerun resumes."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from experiments.cli import main
from experiments.errors import ConfigError
from experiments.sweep import load_sweep

SWEEP = """
seeds = 2
first_seed = 5
agents_per_process = 2

[base]
world = { max_time_s = 1.5 }

[grid]
"network.faults.default.drop_p" = [0.0, 0.5]
"""


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_sweep_table_plots_and_resume(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                      ) -> None:
    spec = tmp_path / "s.toml"
    spec.write_text(SWEEP)
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out)]) == 0
    df = pd.read_csv(out / "results.csv")
    assert len(df) == 4
    assert sorted(df["seed"].unique()) == [5, 6]
    assert set(df["network.faults.default.drop_p"]) == {0.0, 0.5}
    lossy = df[df["network.faults.default.drop_p"] == 0.5]
    assert (lossy["links_dropped"] > 0).all()
    assert (out / "sweep_drop_p.png").read_bytes()[:4] == b"\x89PNG"
    capsys.readouterr()
    assert main(["sweep", str(spec), "--out", str(out)]) == 0
    assert "2 of 2 cells already done" in capsys.readouterr().err
    assert len(pd.read_csv(out / "results.csv")) == 4


def test_a_bad_cell_is_refused_before_anything_runs(tmp_path: Path) -> None:
    spec = tmp_path / "bad.toml"
    spec.write_text('[grid]\n"network.faults.default.drop_p" = [0.1, 1.5]\n')
    with pytest.raises(ConfigError, match=r"drop_p"):
        load_sweep(spec)
    spec.write_text("[grid]\nx = []\n")
    with pytest.raises(ConfigError, match="no values"):
        load_sweep(spec)


def test_in_process_sweeps(tmp_path: Path) -> None:
    spec = tmp_path / "b.toml"
    spec.write_text('mode = "inprocess"\nseeds = 3\n[grid]\n'
                    '"world.attack_bearing_deg" = [90.0, 225.0]\n')
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o")]) == 0
    df = pd.read_csv(tmp_path / "o" / "results.csv")
    assert len(df) == 6 and df["reached"].all()


def test_schemes_and_fields_varied_together_are_dimensions(tmp_path: Path) -> None:
    """``scheme`` is one of Table 1's schemes; ``"a+b"`` varies two fields together."""
    spec = tmp_path / "n.toml"
    spec.write_text('mode = "inprocess"\nseeds = 2\n[base]\nworld = { max_time_s = 3.0 }\n'
                    '[grid]\n"world.sensing_sigma_m+world.sensing_sigma_deg" = '
                    '[[0.0, 0.0], [20.0, 0.5]]\nscheme = ["non_cooperative", "rm_rho_0.95"]\n')
    cells = load_sweep(spec).cells()
    assert cells[1] == {"world.sensing_sigma_m": 0.0, "world.sensing_sigma_deg": 0.0,
                        "scheme": "rm_rho_0.95"}
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o")]) == 0
    df = pd.read_csv(tmp_path / "o" / "results.csv")
    assert len(df) == 8 and set(df["scheme"]) == {"non_cooperative", "rm_rho_0.95"}
    assert set(zip(df["world.sensing_sigma_m"], df["world.sensing_sigma_deg"],
                   strict=True)) == {(0.0, 0.0), (20.0, 0.5)}
    assert (tmp_path / "o" / "sweep_sensing_sigma_m_sensing_sigma_deg.png").exists()
    spec.write_text('[grid]\n"world.sensing_sigma_m+world.sensing_sigma_deg" = [1.0]\n')
    with pytest.raises(ConfigError, match="each value is a list of 2"):
        load_sweep(spec)
    spec.write_text('[grid]\nscheme = ["rm_rho_0.5"]\n')
    with pytest.raises(ConfigError, match=r"unknown scheme 'rm_rho_0\.5'"):
        load_sweep(spec)


def test_the_default_sweep_is_valid() -> None:
    spec = load_sweep(Path(__file__).parents[2] / "experiments" / "default_sweep.toml")
    assert len(spec.cells()) == 36
    assert len(load_sweep(Path(__file__).parents[2] / "experiments" / "bearing_sweep.toml")
               .cells()) == 13
    assert len(load_sweep(Path(__file__).parents[2] / "experiments" / "noise_sweep.toml")
               .cells()) == 12
    assert len(load_sweep(Path(__file__).parents[2] / "experiments" / "crm_sweep.toml")
               .cells()) == 10


def test_a_cell_is_reused_only_with_the_same_resolved_configuration(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = tmp_path / "b.toml"
    grid = '[grid]\n"world.attack_bearing_deg" = [180.0, 225.0]\n'
    spec.write_text('mode = "inprocess"\nseeds = 2\n' + grid)
    out = tmp_path / "o"
    assert main(["sweep", str(spec), "--out", str(out)]) == 0
    first = pd.read_csv(out / "results.csv")
    capsys.readouterr()
    spec.write_text('mode = "inprocess"\nseeds = 2\n[base]\nlearner = { rho = 0.95 }\n' + grid)
    assert main(["sweep", str(spec), "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "already done" not in err and "moved to results.stale.csv" in err
    second = pd.read_csv(out / "results.csv")
    assert len(second) == 4 and set(second["config_hash"]).isdisjoint(first["config_hash"])
    assert (second["time_to_honeypot_s"] != first["time_to_honeypot_s"]).any()
    pd.testing.assert_frame_equal(pd.read_csv(out / "results.stale.csv"), first)
    assert main(["sweep", str(spec), "--out", str(out)]) == 0
    assert "2 of 2 cells already done" in capsys.readouterr().err
