"""The in-process runner: determinism and the qualitative claims of Table 1."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from experiments.config import ExperimentConfig
from experiments.scenarios.honeypot.batch import run_inprocess
from experiments.scenarios.honeypot.metrics import episode_metrics, summarise
from experiments.scenarios.honeypot.schemes import PAPER_TABLE1

CFG = ExperimentConfig()


def test_same_seed_same_trajectory_different_seed_different() -> None:
    c = CFG.with_scheme("rm_rho_0.95")
    a = run_inprocess(c.world, c.learner, [3])
    b = run_inprocess(c.world, c.learner, [3])
    other = run_inprocess(c.world, c.learner, [4])
    assert np.array_equal(a.ft, b.ft)
    assert np.array_equal(a.reward[1:], b.reward[1:])
    assert not np.array_equal(a.ft, other.ft)


def test_a_seed_gives_the_same_episode_alone_or_in_a_batch() -> None:
    c = CFG.with_scheme("rm_rho_1_over_t")
    alone = run_inprocess(c.world, c.learner, [7])
    batch = run_inprocess(c.world, c.learner, [5, 6, 7])
    end = int(alone.end_tick[0])
    assert np.array_equal(alone.ft[: end + 1, 0], batch.ft[: end + 1, 2])


@pytest.fixture(scope="module")
def table() -> dict[str, dict[str, Any]]:
    seeds = list(range(20))
    out: dict[str, dict[str, Any]] = {}
    for name in PAPER_TABLE1:
        c = CFG.with_scheme(name)
        out[name] = summarise(episode_metrics(c.world, run_inprocess(c.world, c.learner, seeds)))
    return out


def test_non_cooperative_never_reaches(table: dict[str, dict[str, Any]]) -> None:
    assert table["non_cooperative"]["reached_fraction"] == 0.0


@pytest.mark.parametrize("scheme", ["rm_rho_1_over_t", "rm_rho_0.95"])
def test_regret_matching_reaches_safely(table: dict[str, dict[str, Any]], scheme: str) -> None:
    s = table[scheme]
    assert s["reached_fraction"] == 1.0
    assert s["worst_case_miss_m"]["mean"] - 3 * s["worst_case_miss_m"]["std"] > 100.0
    noncoop = table["non_cooperative"]["max_separation_m"]["mean"]
    assert s["max_separation_m"]["mean"] < 0.6 * noncoop
    paper = PAPER_TABLE1[scheme]
    assert s["time_to_honeypot_s"]["mean"] == pytest.approx(paper["time_mean"], rel=0.15)
    assert s["worst_case_miss_m"]["mean"] == pytest.approx(paper["miss_mean"], rel=0.15)


def test_discount_reaches_sooner(table: dict[str, dict[str, Any]]) -> None:
    """The paper's claim for ρ = 0.95 over ρ = 1/t: it completes the task sooner."""
    assert (table["rm_rho_0.95"]["time_to_honeypot_s"]["mean"]
            < table["rm_rho_1_over_t"]["time_to_honeypot_s"]["mean"])


@pytest.mark.parametrize("scenario", ["front", "curved"])
def test_other_scenarios_reach_the_honeypot(scenario: str) -> None:
    c = ExperimentConfig.model_validate({"world": {"scenario": scenario}}).with_scheme(
        "rm_rho_0.95")
    trace = run_inprocess(c.world, c.learner, [0, 1, 2])
    m = episode_metrics(c.world, trace)
    assert all(e.reached for e in m)
    assert all(e.closest_approach_m > 100.0 for e in m)
    if scenario == "front":
        assert all(e.worst_case_miss_m > 100.0 for e in m)
    # The range gate holds whenever the HVA is inside an attacker's FOV (before the attacker
    # passes its FT), within a few metres where no heading was feasible (the fallback).
    watched = trace.in_fov & ~trace.passed
    assert watched.any()
    assert np.all(np.abs(trace.gate[watched]) <= c.world.gate_m + 5.0)
