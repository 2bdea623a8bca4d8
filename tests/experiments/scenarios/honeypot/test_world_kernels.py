"""The compiled step of one episode equals :func:`honeypot.dynamics.step` bit for bit."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from experiments.scenarios.honeypot import dynamics as dyn
from experiments.scenarios.honeypot import world_kernels as compiled
from experiments.scenarios.honeypot.world import HoneypotWorld
from experiments.scenarios.honeypot.world_params import WorldParams

FIELDS = ("ship", "honeypot", "ft", "ft_heading", "attacker", "gamma", "los")

SWITCHES: list[dict[str, Any]] = [
    {}, {"scenario": "front"}, {"scenario": "curved"}, {"n_agents": 1}, {"n_agents": 6},
    {"n_headings": 300}, {"speed_factors": (1.0, 0.9, 1.1, 1.0)},
    {"nav_constant": 4.0, "dt_s": 0.05, "honeypot_speed_factor": 0.0},
    {"attacker_speed_mps": 250.0, "ship_speed_mps": 15.0, "attack_bearing_deg": 10.0},
]


@pytest.mark.parametrize("fields", SWITCHES)
def test_compiled_step_equals_the_numpy_step(fields: dict[str, Any]) -> None:
    """Random headings every tick, through the whole engagement and past its end: every
    field of the state identical, and the end test with it."""
    params = WorldParams.model_validate(fields)
    rng = np.random.default_rng(len(fields))
    tables = compiled.tables(params)
    ref = mine = dyn.initial(params, batch=1)
    passed_at = []
    for _ in range(params.max_ticks + 20):
        headings = rng.integers(0, params.n_headings, size=(1, params.n_agents))
        ref = dyn.step(params, ref, headings)
        mine, passed = compiled.step(tables, mine, headings)
        for name in FIELDS:
            a, b = getattr(ref, name), getattr(mine, name)
            assert a.dtype == b.dtype and a.shape == b.shape, name
            assert a.tobytes() == b.tobytes(), (ref.tick, name)
        assert mine.tick == ref.tick
        assert passed == bool(dyn.attackers_passed(params, ref).all()), ref.tick
        passed_at.append(passed)
    assert any(passed_at) and not all(passed_at)  # the end test is exercised both ways


def test_the_world_ends_when_the_numpy_dynamics_say() -> None:
    """The honeypot world, stepped by the compiled step, ends at the tick where every
    attacker has passed its FT under :mod:`experiments.scenarios.honeypot.dynamics`, not before."""
    params = WorldParams()
    world = HoneypotWorld(params)
    world.reset(0)
    state = dyn.initial(params, batch=1)
    while not world.done():
        world.step([{"heading": 4}] * params.n_agents)
        state = dyn.step(params, state, np.full((1, params.n_agents), 4))
        for name in FIELDS:
            assert np.array_equal(getattr(world.state, name), getattr(state, name)), name
        ended = state.tick >= params.max_ticks or dyn.attackers_passed(params, state).all()
        assert world.done() == ended
    assert 0 < world.tick <= params.max_ticks
