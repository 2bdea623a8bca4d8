"""The command line: help, errors that name the field, JSON and files written."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from experiments.cli import main
from experiments.config import load_config
from experiments.errors import ConfigError


def test_help_lists_every_command(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for cmd in ("table", "figures", "config", "bench"):
        assert cmd in out


def test_table_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "t.json"
    assert main(["table", "--seeds", "3", "--json", str(path)]) == 0
    doc = json.loads(path.read_text())
    assert doc["scenario"] == "behind" and doc["seeds"] == 3
    assert set(doc["schemes"]) == {"non_cooperative", "rm_rho_1_over_t", "rm_rho_0.95"}
    s = doc["schemes"]["rm_rho_0.95"]
    assert set(s) >= {"reached_fraction", "time_to_honeypot_s", "worst_case_miss_m",
                      "max_separation_m"}
    assert set(s["time_to_honeypot_s"]) == {"mean", "std"}
    assert doc["schemes"]["non_cooperative"]["time_to_honeypot_s"]["mean"] is None
    assert [r["seed"] for r in s["per_seed"]] == [0, 1, 2]  # the values behind the means
    assert "paper" in capsys.readouterr().out


def test_figures_writes_pngs_and_a_csv_pandas_reads(tmp_path: Path) -> None:
    assert main(["figures", "--seed", "1", "--out", str(tmp_path)]) == 0
    names = {p.name for p in tmp_path.iterdir()}
    for expected in ("fig3_trajectories_behind.png", "fig5_separation.png",
                     "fig6_range_gate.png", "fig7_miss_distance.png", "fig8_reward.png",
                     "regret_convergence.png", "series.csv"):
        assert expected in names
    df = pd.read_csv(tmp_path / "series.csv")
    assert set(df["agent"]) == {0, 1, 2, 3}
    assert (tmp_path / "fig5_separation.png").read_bytes()[:4] == b"\x89PNG"


def test_bad_config_names_the_field(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[world]\ngate_m = -5\n[learner]\nrho = 3\n")
    assert main(["config", "--config", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "world.gate_m" in err and "learner.rho" in err


def test_unknown_field_and_missing_file_are_clear(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[world]\nsenario = 'behind'\n")
    with pytest.raises(ConfigError, match=r"world\.senario"):
        load_config(bad)
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "nope.toml")
    broken = tmp_path / "broken.toml"
    broken.write_text("[world\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(broken)


def test_config_round_trips_through_toml(tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["config", "--set", "world.scenario=front", "--seed", "9"]) == 0
    text = capsys.readouterr().out
    path = tmp_path / "c.toml"
    path.write_text(text)
    cfg = load_config(path)
    assert cfg.world.scenario == "front" and cfg.seed == 9


def _error(capsys: pytest.CaptureFixture[str], argv: list[str], status: int = 2) -> str:
    """Run ``argv``; check its exit status and that it printed no traceback; its stderr."""
    assert main(argv) == status
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    return err


def test_flag_errors_name_the_flag(capsys: pytest.CaptureFixture[str]) -> None:
    err = _error(capsys, ["run", "--drop", "1.5"])
    assert "--drop: must be >= 0 and <= 1 (got 1.5)" in err
    err = _error(capsys, ["config", "--set", "learner.rho=1.5"])
    assert "--set learner.rho:" in err and err.count("1.5") == 1
    err = _error(capsys, ["agent", "--run-id", "r", "--id", "0", "--connect", "bogus"])
    assert "--connect: endpoint 'bogus'" in err and "pydantic" not in err


def test_an_edge_list_is_checked_against_the_run(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    edges = tmp_path / "edges.txt"
    edges.write_text("0 1\n1 2\n2 3\n3 9\n")
    err = _error(capsys, ["config", "--set", "network.topology.name=file", "--set",
                          f"network.topology.file={edges}"])
    assert f"{edges}:4: unknown agent 9" in err


def test_outputs_that_cannot_be_written_are_refused_first(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    for argv in (["run", "--json", str(blocker / "r.json")], ["run", "--out", str(blocker)],
                 ["table", "--json", str(tmp_path)], ["figures", "--out", str(blocker / "f")],
                 ["secure", "init", str(blocker / "creds"), "--run-id", "r"]):
        err = _error(capsys, argv)
        assert str(blocker if argv[0] != "table" else tmp_path) in err, argv
    assert not (tmp_path / "runs").exists()


def test_secure_init_refuses_old_credentials_unless_forced(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    creds = tmp_path / "creds"
    assert main(["secure", "init", str(creds), "--run-id", "r", "--agents", "4"]) == 0
    err = _error(capsys, ["secure", "init", str(creds), "--run-id", "r", "--agents", "2"])
    assert "--force" in err
    assert main(["secure", "init", str(creds), "--run-id", "r", "--agents", "2",
                 "--force"]) == 0
    assert not (creds / "agent-3.pem").exists()  # nothing of the older CA is left


def test_a_bug_is_a_traceback_that_says_so(monkeypatch: pytest.MonkeyPatch,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    import experiments.cli as cli

    def broken(_: object) -> int:
        raise ValueError("an internal slip")

    monkeypatch.setitem(cli.COMMANDS, "config", broken)
    assert main(["config"]) == cli.BUG_EXIT
    err = capsys.readouterr().err
    assert "Traceback" in err and "bug in decoynet" in err


def test_config_explains_every_field(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["config"]) == 0
    lines = capsys.readouterr().out.splitlines()
    fields = [k for k, line in enumerate(lines)
              if " = " in line and not line.startswith("[") and not line.endswith("(unset)")
              and not line.startswith("# ")]
    assert len(fields) > 50
    for k in fields:
        assert lines[k - 1].startswith("# "), lines[k]
    text = "\n".join(lines)
    assert "# independent loss probability; >= 0, <= 1\ndrop_p = 0.0" in text
    assert "one of behind, front, curved" in text and "[m/s]" in text


def test_run_files_agree_with_each_other(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert main(["run", "--inprocess", "--set", "world.max_time_s=2.0", "--out",
                 str(out)]) == 0
    trace = pd.read_csv(out / "trace.csv")
    world = json.loads((out / "world.json").read_text())
    assert world["episodes"][0]["ticks"] == trace["tick"].nunique() == 21  # one count
    assert trace["time_s"].tolist()[::4] == [round(0.1 * t, 10) for t in range(21)]
    assert set(trace["ft_heading_deg"] / 10.0) == set(trace["ft_heading"].astype(float))
    assert "max_avg_regret" in trace.columns and "max_regret" not in trace.columns
    links = (out / "links.csv").read_text().splitlines()
    assert links == ["episode,tick,src,dst,msg_tick,reason,delay_ticks"]  # ideal: a header


def test_figures_from_a_run_directory_draw_what_was_recorded(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = tmp_path / "run"
    assert main(["run", "--inprocess", "--seed", "2", "--set", "world.max_time_s=20.0",
                 "--out", str(run)]) == 0
    assert main(["figures", "--from", str(run), "--out", str(tmp_path / "from")]) == 0
    assert main(["figures", "--seed", "2", "--scheme", "rm_rho_1_over_t", "--set",
                 "world.max_time_s=20.0", "--out", str(tmp_path / "sim")]) == 0
    recorded = pd.read_csv(tmp_path / "from" / "series.csv")
    pd.testing.assert_frame_equal(recorded, pd.read_csv(tmp_path / "sim" / "series.csv"))
    trace = pd.read_csv(run / "trace.csv")
    for column in ("time_s", "ft_heading_deg"):  # the run's files agree
        assert recorded[column].tolist() == trace[column].tolist()
    assert sorted(p.name for p in (tmp_path / "from").glob("*.png")) == sorted(
        p.name for p in (tmp_path / "sim").glob("*.png"))
    err = _error(capsys, ["figures", "--from", str(run), "--episode", "5", "--out",
                          str(tmp_path / "x")])
    assert "no episode 5" in err


def test_the_table_is_the_same_from_one_worker_or_several() -> None:
    from experiments.scenarios.honeypot.table import compute_table

    cfg = load_config(None)
    one = compute_table(cfg, list(range(6)), ["rm_rho_0.95"], workers=1)
    two = compute_table(cfg, list(range(6)), ["rm_rho_0.95"], workers=2)
    for doc in (one, two):
        doc["schemes"]["rm_rho_0.95"].pop("wall_s")
    assert one == two


def test_an_edge_list_is_checked_before_any_process_starts(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    edges = tmp_path / "edges.txt"
    edges.write_text("0 1\n1 2 dorp_p=0.1\n")
    out = tmp_path / "run"
    assert main(["run", "--scenario", "null", "--edges", str(edges), "--out", str(out)]) == 2
    assert f"{edges}:2: unknown link setting 'dorp_p'" in capsys.readouterr().err
    assert not out.exists()
    edges.write_text("0 1\n1 2 drop_p=0.5\n2 3\n3 0\n")
    assert main(["run", "--inprocess", "--scenario", "null", "--set", "world.ticks=20",
                 "--edges", str(edges), "--out", str(out)]) == 0
    assert 'name = "file"' in (out / "config.toml").read_text()


def test_a_scenario_without_metrics_gets_an_entry_per_episode(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out, doc = tmp_path / "run", tmp_path / "run.json"
    assert main(["run", "--inprocess", "--scenario", "null", "--episodes", "2", "--set",
                 "world.ticks=30", "--out", str(out), "--json", str(doc)]) == 0
    episodes = json.loads(doc.read_text())["episodes"]
    assert [(e["episode"], e["ticks"], e["late_actions"]) for e in episodes] == [
        (0, 30, 0), (1, 30, 0)]
    assert all(e["wall_s"] > 0 for e in episodes)
    header = [x for x in capsys.readouterr().out.splitlines() if x.lstrip().startswith(
        "episode")]
    assert header and header[0].split() == ["episode", "ticks", "late_actions", "wall_s"]
