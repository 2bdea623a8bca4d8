"""What one decoy hears: the freshest state per peer, its bookkeeping, and its counts."""

from __future__ import annotations

import numpy as np
import pytest

from agents.inbox import Inbox
from comms.links import FaultParams, UnreliableLinks
from comms.messages import Share
from comms.params import NetworkParams
from comms.topology import TopologyParams, builtin


def _state(agent: int, tick: int) -> Share:
    return Share(schema_name="test", schema_version=1, episode=0, tick=tick, agent=agent,
                 data={"x": float(tick)})


def _ideal(me: int = 0, n: int = 3) -> Inbox:
    return Inbox(me=me, n=n, network=NetworkParams(), impairment=None)


def test_the_freshest_state_no_later_than_the_tick_whatever_the_arrival_order() -> None:
    box = _ideal()
    box.advance(5)
    for tick in (3, 5, 1, 6, 4):
        box.arrive(_state(1, tick))
    latest = box.latest(1, 5)
    assert latest is not None and latest.tick == 5  # tick 6 is not used before its time
    assert box.latest(2, 5) is None
    assert box.used(5) == ((1, 5, False),)
    heard = box.heard(5)
    assert list(heard) == [1] and heard[1].tick == 5 and heard[1].data == {"x": 5.0}
    assert box.heard(7)[1].age == 1  # tick 6 is the freshest by tick 7


def test_a_forecast_is_used_from_its_tick_on_and_never_for_a_past_tick() -> None:
    box = _ideal()
    box.advance(4)
    box.arrive(_state(1, 4))
    box.arrive(_state(1, 5))  # said ahead
    box.arrive(_state(2, 3))
    assert [(j, k.tick) for j, k in box.heard_latest(4)] == [(1, 4), (2, 3)]
    box.advance(5)
    assert [(j, k.tick) for j, k in box.heard_latest(5)] == [(1, 5), (2, 3)]
    box.arrive(_state(1, 2))  # late, and older than what it knows
    assert box.used(5) == ((1, 5, False), (2, 3, False))
    with pytest.raises(ValueError, match="tick 4 has passed"):
        box.latest(1, 4)


def test_forgetting_keeps_each_peers_latest_state() -> None:
    box = _ideal()
    box.advance(10)
    for tick in range(11):
        box.arrive(_state(1, tick))
    box.forget(8)
    assert box.arrived == {(1, 8), (1, 9), (1, 10)}
    latest = box.latest(1, 10)
    assert latest is not None and latest.tick == 10


def test_a_state_sent_ahead_is_counted_when_its_tick_comes() -> None:
    box = _ideal()
    box.advance(4)
    box.arrive(_state(1, 4))
    box.arrive(_state(1, 5))  # a prediction for the next tick
    assert (box.counts[1].sent, box.counts[1].delivered) == (1, 1)
    box.advance(5)
    assert (box.counts[1].sent, box.counts[1].delivered) == (2, 2)
    box.arrive(_state(1, 6))  # the episode ends at tick 5: never counted
    assert (box.counts[1].sent, box.counts[1].delivered) == (2, 2)


def test_a_faulty_link_counts_a_drop_at_the_messages_tick() -> None:
    faults = FaultParams.model_validate({"default": {"drop_p": 1.0}})
    adj = ~np.eye(2, dtype=bool)
    net = NetworkParams.model_validate({"faults": faults.model_dump()})
    box = Inbox(me=0, n=2, network=net,
                impairment=UnreliableLinks(faults, adj, None, seed=7, dt_s=0.1))
    box.advance(0)
    assert not box.arrive(_state(1, 0)) and not box.arrive(_state(1, 1))
    assert (box.counts[1].sent, box.counts[1].dropped) == (1, 1)
    assert box.take_events(0) == ()  # reported with the first action after its tick
    assert box.take_events(1) == ((0, 1, "dropped", 0),)
    box.advance(1)
    assert (box.counts[1].sent, box.counts[1].dropped) == (2, 2)
    assert box.take_events(2) == ((1, 1, "dropped", 0),) and box.take_events(3) == ()


def test_in_real_time_a_latency_runs_from_the_receipt() -> None:
    """A share taken in late is held only for what is left of its latency, and delivered at
    once when that has passed."""
    faults = FaultParams.model_validate({"default": {"latency_ms": 30.0}})
    held: list[tuple[float, int]] = []
    box = Inbox(me=0, n=2, network=NetworkParams(), impairment=UnreliableLinks(
        faults, ~np.eye(2, dtype=bool), None, seed=7, dt_s=0.1),
        hold=lambda ms, msg, _ticks: held.append((ms, msg.tick)))
    box.advance(3)
    assert not box.arrive(_state(1, 3), waited_ms=12.0)
    assert held == [(18.0, 3)]
    assert box.arrive(_state(1, 2), waited_ms=31.0)  # its latency is over: delivered now
    assert held == [(18.0, 3)] and box.latest(1, 3) is not None


@pytest.mark.parametrize("faults", [{}, {"default": {"latency_ticks": 1}}])
def test_the_shares_expected_at_a_tick_are_those_the_links_deliver_then(
        faults: dict[str, object]) -> None:
    """On a topology of perfect links, a tick's expected shares are its linked peers' of that
    tick; with a latency, the shares sent a tick before."""
    params = FaultParams.model_validate(faults)
    ring = builtin(TopologyParams(name="ring"), 6, seed=0)
    links = UnreliableLinks(params, ring, None, seed=7, dt_s=0.1)
    box = Inbox(me=0, n=6, network=NetworkParams(), impairment=links)
    assert links.perfect == (not faults)
    want = {5: {1, 5}} if not faults else {4: {1, 5}}
    assert box.expected(5, present={1, 2, 3, 4, 5}) == want
    assert box.expected(5, present={2, 5}) == {next(iter(want)): {5}}
