"""Faulty networks: reproducible, complete, never deadlocked; measured as configured."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from comms.memory import MemoryHub, MemoryTransport
from experiments.config import ExperimentConfig
from experiments.processes import LaunchOptions, launch
from experiments.scenarios.honeypot.batch import Trace
from experiments.scenarios.honeypot.records import read_trace
from tests.nodes import run_nodes
from world.node import WorldReport

FAST = {"action_deadline_s": 5.0, "peer_deadline_s": 5.0}


async def _run(tmp: Path, run: str, network: dict[str, Any], seed: int = 3,
               world: dict[str, Any] | None = None) -> tuple[WorldReport, Trace]:
    learner = {"peer_estimate": network.get("peer_estimate", "last")}
    network = {k: v for k, v in network.items() if k != "peer_estimate"}
    cfg = ExperimentConfig.model_validate({"seed": seed, "network": network, "runtime": FAST,
                                           "world": world or {}, "learner": learner})
    hub = MemoryHub()
    tmp.mkdir(parents=True, exist_ok=True)
    return await run_nodes(cfg, run, MemoryTransport(hub),
                           [MemoryTransport(hub) for _ in range(4)], [[0], [1], [2], [3]], tmp)


def _ages(df: pd.DataFrame) -> np.ndarray:
    """Each row's ages of the four decoys' states (the trace's ``age_<j>`` columns)."""
    ages: np.ndarray = df[[f"age_{j}" for j in range(4)]].to_numpy()
    return ages


def _same(a: Trace, b: Trace) -> bool:
    return all(np.array_equal(getattr(a, k), getattr(b, k), equal_nan=True)
               for k in ("ft", "attacker", "heading", "reward", "end_tick"))


NASTY = {
    "topology": {"name": "ring"},
    "faults": {"default": {"drop_p": 0.2, "latency_ticks": 1, "jitter_ticks": 1,
                           "duplicate_p": 0.05, "reorder_p": 0.05}},
    "relay": True, "peer_estimate": "dead_reckoning",  # the learner's, set by _run
}


async def test_same_seed_same_faults_same_trace(tmp_path: Path, run_id: str) -> None:
    r1, a = await _run(tmp_path / "a", run_id + "a", NASTY)
    r2, b = await _run(tmp_path / "b", run_id + "b", NASTY)
    assert r1.complete and r2.complete
    assert _same(a, b)
    assert r1.by_pair == r2.by_pair
    assert (tmp_path / "a" / "links.csv").read_text() == (tmp_path / "b" / "links.csv").read_text()
    _, c = await _run(tmp_path / "c", run_id + "c", NASTY, seed=4)
    assert not _same(a, c)


async def test_measured_drop_fraction_matches_the_setting(tmp_path: Path, run_id: str) -> None:
    report, _ = await _run(tmp_path, run_id, {"faults": {"default": {"drop_p": 0.25}}})
    t = report.link_totals()
    assert t["sent"] > 6000
    assert t["dropped"] / t["sent"] == pytest.approx(0.25, abs=0.02)
    # Every message is delivered or dropped, but the states shared for the tick after the
    # last (one per link, at most 4 × 3), still held for their tick when the episode ended.
    assert 0 <= t["sent"] - t["delivered"] - t["dropped"] <= 12
    events = pd.read_csv(tmp_path / "links.csv")
    logged = int((events["reason"] == "dropped").sum())
    assert t["dropped"] - 12 <= logged <= t["dropped"]  # the same, but for the tick after


@pytest.mark.parametrize("network", [
    {"faults": {"default": {"drop_p": 0.9}}},
    {"topology": {"name": "line"}},
    {"faults": {"schedule": [
        {"kind": "partition", "at_s": 0.0, "groups": {"alone": [3], "rest": [0, 1, 2]}},
        {"kind": "heal", "at_s": 30.0}]}},
], ids=["loss-90", "line", "partition-half"])
async def test_harsh_networks_finish_and_record_everything(tmp_path: Path, run_id: str,
                                                           network: dict[str, Any]) -> None:
    report, trace = await _run(tmp_path, run_id, network)
    assert report.complete
    ep = report.episodes[0]
    assert ep.late_actions == 0  # nobody waited for a message the links had dropped
    df = pd.read_csv(tmp_path / "trace.csv")
    assert len(df) == 4 * ep.ticks
    ages = _ages(df).astype(int)
    assert ages.shape == (len(df), 4)
    assert ((ages > 0) | (ages == -1)).any()  # some decoy knew something old, or nothing
    assert int(trace.end_tick[0]) == ep.ticks - 1


async def test_partition_ages_grow_then_heal(tmp_path: Path, run_id: str) -> None:
    network = {"faults": {"schedule": [
        {"kind": "partition", "at_tick": 0, "groups": {"a": [0, 1], "b": [2, 3]}},
        {"kind": "heal", "at_tick": 100}]}}
    _, _ = await _run(tmp_path, run_id, network, world={"max_time_s": 15.0})
    df = pd.read_csv(tmp_path / "trace.csv")
    ages = {(t, a): [int(x) for x in row]
            for t, a, row in zip(df["tick"], df["agent"], _ages(df), strict=True)}
    assert ages[(99, 0)][2] == -1  # never heard across the partition
    assert ages[(99, 0)][1] == 0
    assert ages[(101, 0)][2] <= 1  # healed


async def test_relay_spreads_state_along_a_line(tmp_path: Path, run_id: str) -> None:
    await _run(tmp_path / "plain", run_id + "p", {"topology": {"name": "line"}},
               world={"max_time_s": 2.0})
    await _run(tmp_path / "relay", run_id + "r", {"topology": {"name": "line"}, "relay": True},
               world={"max_time_s": 2.0})
    plain = pd.read_csv(tmp_path / "plain" / "trace.csv")
    relay = pd.read_csv(tmp_path / "relay" / "trace.csv")
    last = plain["tick"].max()

    def age_0_of_3(df: pd.DataFrame) -> int:
        row = df[(df["tick"] == last) & (df["agent"] == 0)]
        return int(row["age_3"].iloc[0])

    assert age_0_of_3(plain) == -1  # 0 and 3 are three hops apart on the line
    assert age_0_of_3(relay) == 2  # relayed hop by hop: one tick per hop after the first


@pytest.mark.slow
@pytest.mark.timeout(180)
async def test_faulty_runs_over_processes_reproduce(tmp_path: Path, run_id: str) -> None:
    network = {k: v for k, v in NASTY.items() if k != "peer_estimate"}
    cfg = ExperimentConfig.model_validate({
        "seed": 8, "network": network, "runtime": FAST, "world": {"max_time_s": 20.0},
        "learner": {"peer_estimate": NASTY["peer_estimate"]}})
    traces = []
    for k in range(2):
        out = tmp_path / str(k)
        result = await launch(cfg, LaunchOptions(out=out, run_id=f"{run_id}-{k}"))
        assert result.complete
        traces.append(read_trace(out / "trace.csv", cfg.world, cfg.learner, 8)[0])
        assert result.world["links"]["dropped"] > 0
    assert _same(*traces)


async def test_realtime_latency_in_milliseconds(tmp_path: Path, run_id: str) -> None:
    """Real time: a 1.2 s link delay (six 200 ms ticks at speed 0.5) ages what decoys know.
    Ticks of 200 ms leave a loaded machine time to act in most of them."""
    cfg = ExperimentConfig.model_validate({
        "seed": 1, "world": {"max_time_s": 3.0},
        "runtime": {"realtime": True, "speed": 0.5, "peer_deadline_s": 0.002},
        "network": {"faults": {"default": {"latency_ms": 1200.0}}}})
    hub = MemoryHub()
    report, _ = await run_nodes(cfg, run_id, MemoryTransport(hub),
                                [MemoryTransport(hub) for _ in range(4)], [[0], [1], [2], [3]],
                                tmp_path)
    assert report.complete
    df = pd.read_csv(tmp_path / "trace.csv")
    late = df[df["tick"] > 15]
    # A decoy that missed a real-time tick has no action, hence no ages, on that row.
    heard = _ages(late.dropna(subset=["age_0"]))
    assert len(heard) >= 8  # enough rows to take a median from, on a busy machine too
    ages = heard.astype(int)
    others = ages[ages != 0]
    # Six ticks here; more when the machine is loaded (the decoys act later), never fewer.
    assert 5 <= np.median(others) <= 15
