"""Every scenario on one runtime: repeated matrix games and PettingZoo environments over
Zenoh processes, the same as in one process; the honeypot as a PettingZoo ParallelEnv."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pydantic import BaseModel

from comms.payload import Field
from experiments.cli import main
from experiments.config import ExperimentConfig, load_config
from experiments.errors import ConfigError
from experiments.processes import LaunchOptions, launch, run_in_memory
from experiments.scenarios.honeypot import dynamics as dyn
from experiments.scenarios.null import SCENARIO as NULL
from experiments.scenarios.null import SCHEMA as NULL_SCHEMA
from experiments.scenarios.null import NullAgent, NullWorld
from world.recorder import ColumnClash

pettingzoo = pytest.importorskip("pettingzoo")
pytest.importorskip("mpe2")


class LooseParams(BaseModel):
    """A scenario's params as a plain model, which would ignore what it does not know."""

    n_agents: int = 4
    ticks: int = 10
    dt_s: float = 0.1


LOOSE = dataclasses.replace(NULL, name="loose", world_params=LooseParams)


def test_unknown_fields_are_refused_whatever_the_scenario_models_say(tmp_path: Path) -> None:
    config = tmp_path / "c.toml"
    config.write_text('scenario = "tests.experiments.test_scenarios:LOOSE"\n'
                      "[world]\nsise = 20\n")
    with pytest.raises(ConfigError, match=r"world\.sise: unknown field \(got 20\)"):
        load_config(config)
    with pytest.raises(ConfigError, match=r"world\.sizee: unknown field"):
        load_config(None, {"scenario": "tests.experiments.test_scenarios:LOOSE",
                           "world.sizee": 20})
    ok = load_config(None, {"scenario": "tests.experiments.test_scenarios:LOOSE",
                            "world.ticks": 20})
    assert ok.world.ticks == 20


CLASHING = dataclasses.replace(NULL_SCHEMA, report={"x": Field("f")})  # and record's x


class ClashingWorld(NullWorld):
    schema = CLASHING


class ClashingAgent(NullAgent):
    schema = CLASHING


CLASH = dataclasses.replace(NULL, name="clash", world=ClashingWorld, agent=ClashingAgent)


async def test_clashing_columns_are_refused_when_the_run_starts(tmp_path: Path) -> None:
    cfg = ExperimentConfig.model_validate(
        {"scenario": "tests.experiments.test_scenarios:CLASH"})
    with pytest.raises(ColumnClash, match=r"trace.csv would have the columns \['x'\] twice"):
        await run_in_memory(cfg, tmp_path)


class BuggyAgent(NullAgent):
    """Agent 2 divides by zero at tick 5: an author's bug."""

    def act(self, tick: int, obs: Any, peers: Any) -> Any:
        if tick == 5 and self.agent == 2:
            return 1 / (tick - 5)
        return super().act(tick, obs, peers)


BUGGY = dataclasses.replace(NULL, name="buggy", agent=BuggyAgent)


@pytest.mark.slow
@pytest.mark.timeout(120)
@pytest.mark.parametrize("inprocess", [False, True], ids=["processes", "in-process"])
def test_an_error_in_the_scenarios_code_is_the_scenarios(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], inprocess: bool) -> None:
    argv = ["run", "--scenario", "tests.experiments.test_scenarios:BUGGY", "--set",
            "world.ticks=5000", "--out", str(tmp_path)]
    assert main([*argv, *(["--inprocess"] if inprocess else [])]) == 3  # not 70, a bug
    err = capsys.readouterr().err
    said = ("the scenario 'tests.experiments.test_scenarios:BUGGY' failed in its "
            "Agent.act: ZeroDivisionError: division by zero")
    assert said in err and "this is a bug in decoynet" not in err
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["status"] == "failed" and run["stopped"] == said  # with its cause
    if inprocess:
        assert "return 1 / (tick - 5)" in err  # the scenario's own frames
    else:  # the run stopped at once
        assert "did not keep up" not in err
        assert len((tmp_path / "trace.csv").read_text().splitlines()) < 4 * 1000


def test_a_scenario_that_fails_at_import_is_named(
        tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "broken_scenario.py").write_text("import dataclasses\nx = (\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    assert main(["run", "--inprocess", "--scenario", "broken_scenario:SCENARIO",
                 "--out", str(tmp_path / "run")]) == 3
    err = capsys.readouterr().err
    assert "'broken_scenario:SCENARIO' failed in its import: SyntaxError" in err
    assert "broken_scenario.py\", line 2" in err


def _cfg(data: dict[str, Any]) -> ExperimentConfig:
    return ExperimentConfig.model_validate({"runtime": {"action_deadline_s": 10.0,
                                                        "peer_deadline_s": 10.0}, **data})


def _same_trace(a: Path, b: Path) -> None:
    assert (a / "trace.csv").read_text() == (b / "trace.csv").read_text()


@pytest.mark.slow
@pytest.mark.timeout(300)
async def test_theorem_1_across_processes(tmp_path: Path) -> None:
    """20 000 rounds of ρ = 1/t regret matching, each player its own process over Zenoh:
    the empirical joint play is a 0.01-CCE (relative to the payoff range)."""
    cfg = _cfg({"scenario": "matrix", "seed": 3,
                "world": {"game": "shapley", "rounds": 20_000}})
    result = await launch(cfg, LaunchOptions(out=tmp_path))
    assert result.complete
    (episode,) = result.episodes
    assert episode["rounds"] == 20_000
    assert episode["cce_gap_normalised"] <= 0.01


@pytest.mark.parametrize("game", ["rock-paper-scissors", "shapley", "coordination",
                                  "matching-pennies", "random"])
async def test_every_built_in_game_runs_and_its_gap_falls(tmp_path: Path, game: str) -> None:
    cfg = _cfg({"scenario": "matrix", "world": {"game": game, "rounds": 2000}})
    result = await run_in_memory(cfg, tmp_path)
    (episode,) = result.episodes
    assert result.complete and episode["rounds"] == 2000
    # O(1/√T): at 2000 rounds well under a tenth of the payoff range.
    assert episode["cce_gap_normalised"] <= 0.1
    assert episode["cce_gap"] >= 0.0


def _results(episodes: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """A run's episodes but for their wall time (a scenario without metrics has it)."""
    return [{k: v for k, v in e.items() if k != "wall_s"} for e in episodes]


@pytest.mark.slow
@pytest.mark.timeout(180)
@pytest.mark.parametrize("scenario", [
    {"scenario": "matrix", "world": {"game": "random", "players": 4, "rounds": 400}},
    {"scenario": "pettingzoo", "world": {"kwargs": {"N": 4, "max_cycles": 40}}},
    {"scenario": "null", "world": {"ticks": 300}},
], ids=["matrix", "mpe2-simple-spread", "null"])
async def test_a_faulty_network_over_processes_equals_one_process(
        tmp_path: Path, scenario: dict[str, Any]) -> None:
    """Separate processes over Zenoh and one process over the in-memory transport, on a
    ring with loss and latency: the same trace, bit for bit."""
    cfg = _cfg({**scenario, "seed": 5, "network": {
        "topology": {"name": "ring"},
        "faults": {"default": {"drop_p": 0.3, "latency_ticks": 2}}}})
    over_zenoh = await launch(cfg, LaunchOptions(out=tmp_path / "zenoh"))
    in_memory = await run_in_memory(cfg, tmp_path / "memory")
    assert over_zenoh.complete and in_memory.complete
    _same_trace(tmp_path / "zenoh", tmp_path / "memory")
    assert _results(over_zenoh.episodes) == _results(in_memory.episodes)
    assert over_zenoh.world["links"]["dropped"] > 0
    assert over_zenoh.world["links"] == in_memory.world["links"]
    # Every record the same, the link events' ticks included.
    for record in ("links.csv", "decisions.csv"):
        assert (tmp_path / "zenoh" / record).read_text() == (
            tmp_path / "memory" / record).read_text(), record


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_run_inprocess_honours_the_network_and_writes_the_run_directory(
        tmp_path: Path) -> None:
    flags = ["--seed", "2", "--topology", "ring", "--drop", "0.3", "--set",
             "world.max_time_s=20.0"]
    assert main(["run", *flags, "--out", str(tmp_path / "zenoh")]) == 0
    assert main(["run", "--inprocess", *flags, "--out", str(tmp_path / "memory"),
                 "--json", str(tmp_path / "memory.json")]) == 0
    _same_trace(tmp_path / "zenoh", tmp_path / "memory")
    for name in ("run.json", "config.toml", "world.json", "metrics.json", "links.csv"):
        assert (tmp_path / "memory" / name).exists(), name
    doc = json.loads((tmp_path / "memory.json").read_text())
    assert doc["links"]["dropped"] > 0


def test_the_honeypot_is_a_pettingzoo_parallel_env() -> None:
    from pettingzoo.test import parallel_api_test, parallel_seed_test

    from experiments.scenarios.pettingzoo.scenario import parallel_env

    parallel_api_test(parallel_env(max_time_s=20.0), num_cycles=250)
    parallel_seed_test(lambda: parallel_env(max_time_s=5.0), num_cycles=100)
    env = parallel_env(n_agents=3)
    obs, _ = env.reset(seed=0)
    assert sorted(obs) == ["decoy_0", "decoy_1", "decoy_2"]
    _, rewards, *_ = env.step({a: 9 for a in env.agents})  # everyone heads North
    assert all(r < 0 for r in rewards.values())  # far from the honeypot: eq. (2) is negative
    # Eq. (2) as written: min_j d_j - w1 max_jk r_jk - w2 l_i, at the state reached.
    s, lp = env.world.state, env.learner
    ft = s.ft[0]
    by_hand = (dyn.miss(env.params, lp.miss_model, s)[0].min()
               - lp.w1 * max(np.hypot(*(a - b)) for a in ft for b in ft)
               - lp.w2 * np.hypot(*(ft - s.honeypot[0]).T))
    np.testing.assert_allclose(list(rewards.values()), by_hand, rtol=1e-12)


def test_an_unknown_scenario_names_the_choices(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["config", "--scenario", "nope"]) == 2
    assert "unknown scenario 'nope'" in capsys.readouterr().err
    assert main(["config", "--scenario", "json:nope"]) == 2
    assert "json has no nope" in capsys.readouterr().err
