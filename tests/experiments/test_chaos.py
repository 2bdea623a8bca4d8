"""The nemesis strikes a real multi-process run; the checker finds every invariant holds,
and finds it when one does not."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from experiments.chaos import INVARIANTS, Strike, chaos, check, plan
from experiments.cli import main
from experiments.config import ExperimentConfig

#: Paper episodes of 8 s (81 ticks).
SHORT = {"world": {"max_time_s": 8.0}}


def test_the_plan_is_seeded_and_schedules_the_network_faults() -> None:
    cfg = ExperimentConfig.model_validate({**SHORT, "episodes": 40})
    struck, strikes = plan(cfg, seed=3, ticks=81)
    assert plan(cfg, seed=3, ticks=81) == (struck, strikes)
    assert plan(cfg, seed=4, ticks=81)[1] != strikes
    assert {s.kind for s in strikes} == {"kill_agent", "pause_agent", "pause_world", "flood"}
    assert all(s.episode >= 1 and 0 < s.tick < 81 for s in strikes)
    kinds = [e.kind for e in struck.network.faults.schedule]
    assert kinds == ["partition", "heal", "set", "set"]


@pytest.mark.slow
@pytest.mark.timeout(300)
async def test_every_invariant_holds_under_every_fault(tmp_path: Path) -> None:
    cfg = ExperimentConfig.model_validate({**SHORT, "episodes": 5, "seed": 2})
    strikes = [Strike(1, 20, "kill_agent", agent=1),
               Strike(2, 15, "pause_agent", agent=2, hold_s=1.8),
               Strike(3, 15, "pause_world", hold_s=1.8),
               Strike(4, 10, "flood", hold_s=2.0)]
    report = await chaos(cfg, tmp_path, seed=2, strikes=strikes)
    assert report.invariants == dict.fromkeys(INVARIANTS, True), report.reasons
    assert report.faults["kill_agent"] == 1 and report.faults["partition"] == 5
    world = json.loads((tmp_path / "world.json").read_text())
    (outage,) = world["outages"]
    assert outage["agent"] == 1 and outage["episode"] == 1  # the kill, seen as it was
    assert world["episodes"][2]["late_by_agent"][2] > 0  # the pause, past the deadline
    assert world["rejected"]["msgpack"] > 0  # the flood, counted and dropped
    # The checker is not blind: a kill it was not told of breaks an invariant.
    check(report, cfg, None)
    assert not report.invariants["episodes_complete"]
    report.reasons.clear()
    report.strikes.append(Strike(3, 5, "kill_agent", agent=0))
    check(report, cfg, None)
    assert "no outage of agent 0" in report.reasons["outages_match_kills"]


def test_chaos_refuses_a_real_time_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                      ) -> None:
    assert main(["chaos", "--set", "runtime.realtime=true", "--out", str(tmp_path)]) == 2
    assert "lock-step" in capsys.readouterr().err
