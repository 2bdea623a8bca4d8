"""Measured impairment matches its configuration; every decision is reproducible."""

from __future__ import annotations

import numpy as np
import pytest

from comms.links import FaultParams, LinkParams, UnreliableLinks

FULL = np.ones((4, 4), dtype=bool) & ~np.eye(4, dtype=bool)


def _links(default: dict[str, object] | None = None, **kw: object) -> UnreliableLinks:
    faults = FaultParams.model_validate({"default": default or {}, **kw})
    return UnreliableLinks(faults, FULL, None, seed=12345, dt_s=0.1)


def _runs(lost: np.ndarray, value: bool) -> list[int]:
    out, k = [], 0
    for x in lost:
        if x == value:
            k += 1
        elif k:
            out.append(k)
            k = 0
    return out


def test_bernoulli_loss_fraction() -> None:
    links = _links({"drop_p": 0.2})
    lost = [not links.decide(0, 1, s).deliver for s in range(20_000)]
    assert np.mean(lost) == pytest.approx(0.2, abs=0.02)


def test_gilbert_elliott_burst_and_gap_lengths() -> None:
    """netem `gemodel p r 1-h 1-k` with 1-h = 1, 1-k = 0: bursts 1/r, gaps 1/p long."""
    p, r = 0.05, 0.25
    links = _links({"gilbert_elliott": (p, r, 1.0, 0.0)})
    lost = np.array([not links.decide(1, 2, s).deliver for s in range(200_000)])
    assert np.mean(_runs(lost, True)) == pytest.approx(1 / r, rel=0.10)
    assert np.mean(_runs(lost, False)) == pytest.approx(1 / p, rel=0.10)
    assert lost.mean() == pytest.approx(p / (p + r), rel=0.10)


def test_gilbert_elliott_partial_losses() -> None:
    links = _links({"gilbert_elliott": (0.1, 0.3, 0.6, 0.05)})
    lost = np.array([not links.decide(0, 3, s).deliver for s in range(100_000)])
    bad = 0.1 / 0.4
    assert lost.mean() == pytest.approx(bad * 0.6 + (1 - bad) * 0.05, rel=0.10)


def test_latency_and_jitter_histograms() -> None:
    links = _links({"latency_ticks": 10, "jitter_ticks": 2, "latency_ms": 20.0,
                    "jitter_ms": 5.0, "jitter_dist": "normal"})
    v = [links.decide(0, 1, s) for s in range(20_000)]
    ticks = np.array([x.delay_ticks for x in v])
    ms = np.array([x.delay_ms for x in v])
    assert ms.mean() == pytest.approx(20.0, abs=0.2)
    assert ms.std() == pytest.approx(5.0, rel=0.05)
    assert ticks.mean() == pytest.approx(10.0, abs=0.05)
    assert ticks.std() == pytest.approx(2.0, rel=0.05)
    assert ticks.min() >= 10 - 8 and ticks.max() <= 10 + 8
    uni = _links({"latency_ticks": 4, "jitter_ticks": 2})
    t = np.array([uni.decide(0, 1, s).delay_ticks for s in range(20_000)])
    counts = np.bincount(t, minlength=7)[2:7] / t.size
    # round(U(-2, 2)): ±2 have half the mass of the inner values.
    np.testing.assert_allclose(counts, [0.125, 0.25, 0.25, 0.25, 0.125], atol=0.015)


def test_duplication_and_reordering_rates() -> None:
    links = _links({"duplicate_p": 0.1, "reorder_p": 0.05})
    v = [links.decide(2, 0, s) for s in range(20_000)]
    assert np.mean([x.duplicate for x in v]) == pytest.approx(0.1, abs=0.01)
    assert np.mean([x.reordered for x in v]) == pytest.approx(0.05, abs=0.01)
    assert all(x.delay_ticks == 1 for x in v if x.reordered)


def test_decisions_depend_only_on_seed_link_and_sequence() -> None:
    a = _links({"drop_p": 0.5, "gilbert_elliott": (0.1, 0.2, 1.0, 0.0), "jitter_ticks": 3})
    b = _links({"drop_p": 0.5, "gilbert_elliott": (0.1, 0.2, 1.0, 0.0), "jitter_ticks": 3})
    forward = [a.decide(0, 1, s) for s in range(500)]
    # Another instance, other links interleaved, and a repeated decision in between.
    mixed = []
    for s in range(500):
        b.decide(1, 0, s)
        mixed.append(b.decide(0, 1, s))
        if s == 250:
            assert b.decide(0, 1, 100) == forward[100]
    assert mixed == forward
    other = UnreliableLinks(a.faults, FULL, None, seed=1, dt_s=0.1)
    assert [other.decide(0, 1, s) for s in range(500)] != forward
    # Shared by several inboxes, each forgetting in turn: the same verdicts after it.
    for before in (200, 200, 100, 300):
        b.forget(before)
    assert [b.decide(0, 1, s) for s in range(500)] == forward


def test_schedule_of_events() -> None:
    links = _links(schedule=[
        {"kind": "link_down", "at_tick": 10, "src": 0, "dst": 1},
        {"kind": "link_up", "at_tick": 20, "src": 0, "dst": 1},
        {"kind": "agent_down", "at_s": 3.0, "agent": 2},
        {"kind": "agent_up", "at_s": 4.0, "agent": 2},
        {"kind": "partition", "at_tick": 50, "groups": {"a": [0, 1], "b": [2, 3]}},
        {"kind": "heal", "at_tick": 60},
        {"kind": "set", "at_tick": 70, "params": {"drop_p": 1.0}},
    ])
    assert links.decide(0, 1, 9).deliver and not links.decide(0, 1, 10).deliver
    assert links.decide(0, 1, 10).reason == "link_down" and links.decide(1, 0, 15).deliver
    assert links.decide(0, 1, 20).deliver
    assert links.decide(2, 3, 35).reason == "agent_down"
    assert links.decide(3, 2, 35).reason == "agent_down" and links.decide(2, 3, 40).deliver
    assert links.decide(0, 2, 55).reason == "partitioned" and links.decide(0, 1, 55).deliver
    assert links.decide(0, 2, 60).deliver
    assert links.decide(0, 2, 70).reason == "dropped"


def test_missing_links_and_bad_settings() -> None:
    adj = np.zeros((3, 3), dtype=bool)
    adj[0, 1] = True
    links = UnreliableLinks(FaultParams(), adj, None, seed=0, dt_s=0.1)
    assert links.decide(1, 0, 0).reason == "no_link" and links.decide(0, 1, 0).deliver
    with pytest.raises(ValueError, match="gilbert_elliott"):
        LinkParams(gilbert_elliott=(0.1, 2.0, 1.0, 0.0))
    with pytest.raises(ValueError, match="exactly one of at_tick or at_s"):
        FaultParams.model_validate({"schedule": [{"kind": "heal"}]})


@pytest.mark.parametrize("faults", [
    FaultParams(),
    FaultParams(default=LinkParams(drop_p=0.3)),
    FaultParams.model_validate({"schedule": [{"kind": "link_down", "at_tick": 3}]}),
])
def test_a_network_without_faults_decides_as_the_full_rules_do(faults: FaultParams) -> None:
    """Where no link has a fault (the fast path) and where some do, every verdict is the
    one the full rules give."""
    adj = np.random.default_rng(1).random((6, 6)) < 0.5
    links = UnreliableLinks(faults, adj, None, seed=5, dt_s=0.1)
    for src in range(6):
        for dst in range(6):
            for seq in range(8):
                assert links.decide(src, dst, seq) == links._decide(src, dst, seq)
