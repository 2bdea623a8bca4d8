"""The compiled step equals the NumPy reference, one tick at a time from the same state,
and a batch of episodes steps as each of them alone."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from experiments.scenarios.honeypot import dynamics as dyn
from experiments.scenarios.honeypot import world_kernels as compiled
from experiments.scenarios.honeypot.world import HoneypotWorld
from experiments.scenarios.honeypot.world_params import WorldParams
from tests.experiments.scenarios.honeypot import reference
from tests.experiments.scenarios.honeypot.reference import assert_close

FIELDS = ("ship", "honeypot", "ft", "ft_heading", "attacker", "gamma", "los")

SWITCHES: list[dict[str, Any]] = [
    {}, {"scenario": "front"}, {"scenario": "curved"}, {"n_agents": 1}, {"n_agents": 6},
    {"n_headings": 300}, {"speed_factors": (1.0, 0.9, 1.1, 1.0)},
    {"nav_constant": 4.0, "dt_s": 0.05, "honeypot_speed_factor": 0.0},
    {"attacker_speed_mps": 250.0, "ship_speed_mps": 15.0, "attack_bearing_deg": 10.0},
]


@pytest.mark.parametrize("fields", SWITCHES)
def test_compiled_step_equals_the_reference(fields: dict[str, Any]) -> None:
    """Random headings every tick, through the whole engagement and past its end: every
    field of the state the reference reaches from the compiled step's state, and the end
    test with it."""
    params = WorldParams.model_validate(fields)
    rng = np.random.default_rng(len(fields))
    tables = compiled.tables(params)
    mine = dyn.initial(params, batch=1)
    passed_at = []
    for _ in range(params.max_ticks + 20):
        headings = rng.integers(0, params.n_headings, size=(1, params.n_agents))
        ref = reference.step(params, mine, headings)
        mine, passed = compiled.step(tables, mine, headings)
        for name in FIELDS:
            assert_close(getattr(ref, name), getattr(mine, name), (ref.tick, name))
        assert mine.tick == ref.tick
        assert passed[0] == bool(dyn.attackers_passed(params, mine).all()), ref.tick
        passed_at.append(bool(passed[0]))
    assert any(passed_at) and not all(passed_at)  # the end test is exercised both ways


def test_a_batch_steps_as_each_episode_alone() -> None:
    """The in-process runner's batch of seeds and a world process's one episode take the
    same step: each row of a batch equals that episode stepped alone, bit for bit."""
    params = WorldParams()
    tables = compiled.tables(params)
    rng = np.random.default_rng(0)
    batch = dyn.initial(params, batch=3)
    alone = [dyn.initial(params, batch=1) for _ in range(3)]
    for _ in range(200):
        headings = rng.integers(0, params.n_headings, size=(3, params.n_agents))
        batch, passed = compiled.step(tables, batch, headings)
        for b in range(3):
            alone[b], passed_b = compiled.step(tables, alone[b], headings[b:b + 1].copy())
            assert passed[b] == passed_b[0]
            for name in FIELDS:
                assert np.array_equal(getattr(batch, name)[b], getattr(alone[b], name)[0])


def test_the_world_ends_when_the_attackers_have_passed() -> None:
    """The honeypot world ends at the tick where every attacker has passed its FT under
    :func:`dynamics.attackers_passed`, not before."""
    params = WorldParams()
    world = HoneypotWorld(params)
    world.reset(0)
    while not world.done():
        world.step([{"heading": 4}] * params.n_agents)
        state = world.state
        ended = state.tick >= params.max_ticks or dyn.attackers_passed(params, state).all()
        assert world.done() == ended
    assert 0 < world.tick <= params.max_ticks
