"""``decoynet replay``: a recorded run recomputed in process, bit for bit; a record that was
tampered with or cut short refused at the tick where it stops making sense."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from experiments.config import ExperimentConfig
from experiments.processes import LaunchOptions, launch, run_in_memory
from experiments.replay import ReplayError, play_lockstep, replay

REALTIME_LOSSY = {
    "seed": 5, "world": {"max_time_s": 15.0},
    "runtime": {"realtime": True, "speed": 20.0},
    "network": {"faults": {"default": {"drop_p": 0.2, "latency_ms": 3.0, "jitter_ms": 5.0}}},
}


@pytest.mark.slow
@pytest.mark.timeout(180)
async def test_a_real_time_run_with_late_actions_replays_bit_for_bit(tmp_path: Path,
                                                                     run_id: str) -> None:
    """Real time at 20x (5 ms ticks), 20 % loss and 3 ± 5 ms of delay over Zenoh: actions
    miss their ticks, decoys act on forecasts and old shares, and the replay in process
    gives the same trace.csv and metrics.json."""
    cfg = ExperimentConfig.model_validate(REALTIME_LOSSY)
    out = tmp_path / "run"
    result = await launch(cfg, LaunchOptions(out=out, run_id=run_id))
    assert result.complete
    decisions = pd.read_csv(out / "decisions.csv")
    assert (decisions["on_time"] == 0).any()  # what this test is about: late actions
    said_ahead = decisions[[f"forecast_{j}" for j in range(4)]].fillna(0).to_numpy()
    assert (said_ahead == 1).any()
    cli = subprocess.run([sys.executable, "-m", "experiments.cli", "replay", str(out),
                          "--json", str(tmp_path / "replay.json")], capture_output=True,
                         text=True, timeout=120, check=False)
    assert cli.returncode == 0, cli.stderr
    assert "identical, bit for bit" in cli.stdout
    found = json.loads((tmp_path / "replay.json").read_text())
    recorded = json.loads((out / "metrics.json").read_text())
    assert found["identical"] is True and found["episodes"] == recorded["episodes"]
    assert found["actions"] == len(decisions) and found["on_time"] < len(decisions)


@pytest.fixture
async def recorded(tmp_path: Path) -> Path:
    """A short lock-step run with loss and delay, in this process (the same world and
    agent processes, records and faults as over Zenoh)."""
    cfg = ExperimentConfig.model_validate({
        "seed": 3, "world": {"max_time_s": 6.0},
        "network": {"faults": {"default": {"drop_p": 0.3, "latency_ticks": 1,
                                           "jitter_ticks": 1.0}}}})
    out = tmp_path / "run"
    assert (await run_in_memory(cfg, out)).complete
    assert replay(out).ticks == 61
    return out


def _rows(path: Path) -> list[list[str]]:
    with path.open(newline="") as fh:
        return list(csv.reader(fh))


def _write(path: Path, rows: list[list[str]]) -> None:
    with path.open("w", newline="") as fh:
        csv.writer(fh, lineterminator="\n").writerows(rows)


async def test_a_tampered_record_is_refused_at_the_tick_it_was_changed(
        recorded: Path) -> None:
    """One decoy's record made to say it acted on peer 1's first share, at tick 30."""
    path = recorded / "decisions.csv"
    rows = _rows(path)
    header = rows[0]
    at = next(k for k, r in enumerate(rows[1:], 1) if r[1] == "30" and r[2] == "0")
    assert int(rows[at][header.index("heard_1")]) > 0
    rows[at][header.index("heard_1")] = "0"
    rows[at][header.index("forecast_1")] = "0"
    _write(path, rows)
    with pytest.raises(ReplayError, match="stops making sense at episode 0 tick 30: agent 0"):
        replay(recorded)


async def test_a_record_that_acts_on_a_share_not_yet_made_is_refused(recorded: Path) -> None:
    path = recorded / "decisions.csv"
    rows = _rows(path)
    header = rows[0]
    at = next(k for k, r in enumerate(rows[1:], 1) if r[1] == "12" and r[2] == "2")
    rows[at][header.index("heard_3")] = "40"
    _write(path, rows)
    with pytest.raises(ReplayError, match=r"episode 0 tick 12: agent 2 acted on agent 3's .* "
                                          r"for tick 40, which agent 3 had not made by then"):
        replay(recorded)


async def test_a_record_cut_short_is_refused_where_it_ends(recorded: Path) -> None:
    path = recorded / "decisions.csv"
    rows = _rows(path)
    cut = next(k for k, r in enumerate(rows[1:], 1) if r[1] == "45")
    _write(path, rows[:cut])  # the actions of tick 45 on are missing
    with pytest.raises(ReplayError, match="stops making sense at episode 0 tick 45"):
        replay(recorded)
    path.write_text(path.read_text()[:-9])  # a last line cut in the middle
    with pytest.raises(ReplayError, match=r"decisions.csv:\d+: .* fields"):
        replay(recorded)


async def test_a_trace_cut_short_is_refused_where_it_ends(recorded: Path) -> None:
    path = recorded / "trace.csv"
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(lines[: 1 + 4 * 50]))  # ticks 0..49
    with pytest.raises(ReplayError, match="episode 0 tick 50: the recorded trace ends here"):
        replay(recorded)


def test_a_folder_that_is_not_a_run_is_named(tmp_path: Path) -> None:
    with pytest.raises(ReplayError, match=r"no config\.toml there"):
        replay(tmp_path)


@pytest.mark.parametrize("settings", [
    {"scenario": "matrix", "world": {"game": "shapley", "rounds": 300},
     "learner": {"variant": "conditional"}},
    {"seed": 4, "world": {"max_time_s": 5.0}},
    {"scenario": "pettingzoo"},
])
async def test_a_lock_step_run_in_process_without_messages_gives_the_same_trace(
        tmp_path: Path, settings: dict[str, object]) -> None:
    """:func:`play_lockstep` (what sweeps run in process for any scenario) writes the trace
    that the world and agent processes write over a network, line for line."""
    cfg = ExperimentConfig.model_validate({**settings, "episodes": 2})
    assert (await run_in_memory(cfg, tmp_path / "net")).complete
    episodes = play_lockstep(cfg, tmp_path / "direct")
    assert (tmp_path / "direct" / "trace.csv").read_text() == (
        tmp_path / "net" / "trace.csv").read_text()
    assert episodes == json.loads((tmp_path / "net" / "metrics.json").read_text())["episodes"]
