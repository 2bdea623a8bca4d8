"""The benchmark's pieces run and report every key the JSON promises (no timing asserted)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import msgpack
import pytest

from agents.protocol import Heard
from experiments import bench
from experiments.bench import format_bench, tick_floor, zenoh_rtt


async def test_round_trip_through_the_bridge() -> None:
    rtt = await zenoh_rtt(n=50)
    assert rtt["n"] == 50 and 0 < rtt["median"] <= rtt["p99"]


async def test_the_no_work_tick_moves_every_message_of_a_tick() -> None:
    floor = await tick_floor(n_agents=3, ticks=40, warmup=10)
    assert (await tick_floor(n_agents=1, ticks=5, warmup=1))["states_heard"] == 0
    # Each decoy hears each other decoy's state on every tick, warm-up included.
    assert floor["states_heard"] == 3 * 2 * 50
    assert floor["msgs_per_tick"] == 6 and floor["deliveries_per_tick"] == 12
    assert floor["ticks_per_s"] > 0 and floor["cpu_ms_per_tick"] > 0
    assert floor["bytes"]["obs"] > 0 and floor["bytes"]["action"] > 0


async def test_the_bare_tick_runs_the_science_and_keeps_its_pace() -> None:
    bare = await tick_floor(n_agents=2, ticks=20, warmup=5, bare=True)
    assert bare["states_heard"] == 2 * 1 * 25 and bare["cpu_ms_per_tick"] > 0
    paced = await tick_floor(n_agents=1, ticks=5, warmup=1, period_s=0.02)
    assert paced["tick_ms"] >= 0.8 * 20.0  # 4 periods at least, over 5 ticks


def test_the_bare_tick_decides_as_the_decoys_of_a_run() -> None:
    """A bare decoy's action is its learner's, on the forecasts its peers said."""
    from agents.seeding import run_seeds
    from experiments.echo import BareDecoy, BareWorld
    from experiments.scenarios.honeypot.agent import HoneypotDecoy
    from experiments.scenarios.honeypot.learner_params import LearnerParams
    from experiments.scenarios.honeypot.world_params import WorldParams

    world, bare = BareWorld(2), [BareDecoy(i, 2) for i in range(2)]
    alone = [HoneypotDecoy(WorldParams(n_agents=2), LearnerParams(), i) for i in range(2)]
    for i, d in enumerate(alone):
        d.start(run_seeds(0, 2).agents[i])
    said: list[dict[str, Any] | None] = [None, None]
    for tick in range(5):
        observations = world.observations()
        actions = [b.act(o) for b, o in zip(bare, observations, strict=True)]
        for i, b in enumerate(bare):
            b.hear(actions[1 - i])
        mine = [d.act(tick, world.world.observe(i), _heard(1 - i, said[1 - i], tick))
                for i, d in enumerate(alone)]
        assert [msgpack.unpackb(a)["data"] for a in actions] == [m.action for m in mine]
        said = [m.forecast for m in mine]
        world.step(actions)
    assert world.world.tick == 5


def _heard(peer: int, share: dict[str, Any] | None, tick: int) -> dict[int, Heard]:
    return {} if share is None else {peer: Heard(share, tick, 0)}


def test_the_report_names_every_target() -> None:
    doc = json.loads((Path(__file__).parents[2] / "docs" / "bench.json").read_text())
    assert {"inprocess", "zenoh_rtt_us", "lockstep", "scaling", "realtime"} <= set(doc)
    assert {"table_wall_s", "agent_steps_per_s"} <= set(doc["inprocess"])
    assert {"n_agents", "ticks_per_s", "tick_over_rtt"} <= set(doc["lockstep"])
    assert {"speedup", "jitter_p50_ms", "jitter_p99_ms"} <= set(doc["realtime"])
    assert {"ratio_to_floor", "runs_ticks_per_s"} <= set(doc["lockstep"])
    assert {"alone", "hosted_4"} <= set(doc["work"]["decoy_us_per_tick"])
    assert {"tick_100", "tick_600"} <= set(doc["links_cost"]["us_per_decoy_tick"])
    assert {"peer", "world", "edges"} <= set(doc["deliveries_per_tick"]["ring_16"])
    assert doc["soak"]["episodes"] == 200 and doc["soak"]["rss_mib"]
    assert {"gap_0ms", "gap_100ms"} <= set(doc["idle_penalty"]["us_per_piece"])
    assert {"ratio_to_floor", "cpu_ms_per_tick"} <= set(doc["bare"])
    assert "ratio_to_bare" in doc["lockstep"]
    assert {"ratio_to_lockstep"} <= set(doc["realtime_reference"]["bare"])
    for row in doc["scaling"]:
        assert {"n_agents", "mode", "tick_ms", "msgs_per_tick", "bytes_per_tick",
                "peak_rss_mib"} <= set(row)
    text = format_bench(doc)
    for target in ("decoynet table", "lock-step ticks/s", "real-time p99 jitter"):
        assert target in text


def test_the_links_cost_the_same_late_in_an_episode() -> None:
    """The measurement runs and reports both ticks (its figures are the bench's)."""
    from experiments.bench import links_cost

    cost = links_cost(ticks=120, repeats=1)["us_per_decoy_tick"]
    assert cost["tick_100"] > 0 and cost["tick_120"] > 0


def test_the_idle_penalty_measures_each_gap() -> None:
    """The measurement runs and reports every gap beside the back-to-back figure."""
    from experiments.bench import idle_penalty

    idle = idle_penalty(gaps_s=(0.0, 0.002), pieces=3)
    assert set(idle["us_per_piece"]) == {"gap_0ms", "gap_2ms"}
    assert all(v > 0 for v in idle["us_per_piece"].values())
    assert idle["ratio_to_back_to_back"]["gap_0ms"] == 1.0


async def test_the_null_scenario_is_timed_through_the_runtime() -> None:
    memory = await bench.null_in_memory(ticks=500)
    assert memory["ticks"] == 500 and memory["nodes"] == 5
    assert memory["overhead_us_per_node_tick"] > 0
    run = await bench.launched(bench.null_config(300))
    floor = await bench.tick_floor(4, ticks=300, warmup=50)
    null = bench.runtime_null([run], floor, memory)
    assert null["ticks"] == 300 and null["late_actions"] == 0
    assert null["ratio_to_floor"] == run["ticks_per_s"] / floor["ticks_per_s"]
    assert null["memory"] is memory and null["runs_ticks_per_s"] == [run["ticks_per_s"]]


async def test_the_null_tick_from_scratch_runs_every_tick() -> None:
    scratch = await bench.null_from_scratch(ticks=200)
    assert scratch["ticks"] == 200 and scratch["nodes"] == 5
    assert scratch["ticks_per_s"] > 0 and scratch["us_per_node_tick"] > 0


def test_the_null_scenario_in_memory_is_the_median_of_its_runs() -> None:
    """Run in turn with the tick from scratch: each figure the median run's, every run's
    ticks a second beside it."""
    memory = bench.null_in_memory_runs(repeats=3, ticks=200)
    for figures in (memory, memory["from_scratch"]):
        runs = figures["runs_ticks_per_s"]
        assert len(runs) == 3 and figures["ticks_per_s"] == sorted(runs)[1]
    assert memory["mode"] == "memory" and memory["ticks"] == 200
    assert memory["from_scratch"]["mode"] == "memory, from scratch"


async def test_a_swarm_is_timed_in_real_time_on_its_topology() -> None:
    """The swarm's measurement on a small swarm: its late fraction, jitter and CPU per
    decoy-tick come from a real-time run of the whole team."""
    swarm = await bench.swarm(n_agents=8, degree=2, agents_per_process=4, max_time_s=1.0,
                              lockstep_s=0.5)
    assert swarm["n_agents"] == 8 and swarm["degree"] == 2 and swarm["ticks"] >= 10
    assert swarm["simulated_s"] == pytest.approx(swarm["ticks"] * 0.1)
    assert 0.0 <= swarm["late_fraction"] <= 1.0 and swarm["jitter_p99_ms"] >= 0.0
    assert swarm["cpu_ms_per_decoy_tick"] == pytest.approx(swarm["cpu_ms_per_tick"] / 8)
    demand = swarm["demand"]  # the same team in lock-step: its CPU per tick, every tick
    assert demand["ticks"] >= 5 and demand["cpu_ms_per_tick"] > 0.0
    assert demand["of_real_time"] == pytest.approx(
        demand["cpu_ms_per_tick"] / (100.0 * demand["cores"]))
