"""The dynamics: initial geometry, PN guidance (the reference statement), the step the
runs take (:func:`world_kernels.advance`), batching."""

from __future__ import annotations

import math

import numpy as np
import pytest

from experiments.scenarios.honeypot import dynamics as dyn
from experiments.scenarios.honeypot.geometry import unit, wrap
from experiments.scenarios.honeypot.learner_kernels import start
from experiments.scenarios.honeypot.learner_params import LearnerParams
from experiments.scenarios.honeypot.world_kernels import advance
from experiments.scenarios.honeypot.world_params import WorldParams
from tests.experiments.scenarios.honeypot import reference


def test_initial_geometry_behind() -> None:
    p = WorldParams()
    s = dyn.initial(p, batch=3)
    assert s.ft.shape == (3, 4, 2)
    ranges = np.hypot(s.attacker[..., 0], s.attacker[..., 1])
    np.testing.assert_allclose(ranges, 18_000.0)
    bearings = np.degrees(np.arctan2(s.attacker[0, :, 0], s.attacker[0, :, 1])) % 360.0
    np.testing.assert_allclose(bearings, 225.0 + np.linspace(-6.25, 6.25, 4))
    # Attackers from the SW: honeypot SE of the ship, 300 m away.
    hp = s.honeypot[0]
    assert hp[0] > 0 and hp[1] < 0
    assert math.hypot(*hp) == pytest.approx(300.0)
    # Each attacker points at its FT (the HVA at t = 0).
    los = np.arctan2(-s.attacker[0, :, 1], -s.attacker[0, :, 0])
    np.testing.assert_allclose(s.gamma[0], los)
    assert np.all(s.ft_heading == 9)  # 90° = North with 36 headings


@pytest.mark.parametrize(
    ("scenario", "side", "expected"),
    [("behind", "lateral", 135.0), ("front", "lateral", 135.0), ("behind", "opposite", 135.0),
     ("front", "opposite", 225.0), ("behind", "same", 225.0), ("front", "same", 135.0)],
)
def test_honeypot_side(scenario: str, side: str, expected: float) -> None:
    p = WorldParams.model_validate({"scenario": scenario, "honeypot_side": side})
    assert dyn.honeypot_bearing_deg(p) == pytest.approx(expected)
    hp = dyn.initial(p).honeypot[0]
    assert np.degrees(np.arctan2(hp[0], hp[1])) % 360.0 == pytest.approx(expected)


def test_lateral_honeypot_follows_the_attack_bearing() -> None:
    p = WorldParams(attack_bearing_deg=270.0)
    assert dyn.honeypot_bearing_deg(p) == pytest.approx(180.0)
    assert dyn.honeypot_bearing_deg(WorldParams(honeypot_bearing_deg=200.0)) == 200.0


def test_curved_heading_error() -> None:
    p = WorldParams(scenario="curved")
    s = dyn.initial(p)
    err = np.degrees(wrap(s.gamma[0] - s.los[0]))
    np.testing.assert_allclose(err, np.linspace(30.0, 45.0, 4))


def test_pn_intercepts_a_stationary_target() -> None:
    """An attacker with a large heading error still reaches a target that stands still."""
    p = WorldParams(n_agents=1, scenario="curved", curved_heading_error_deg=(40.0, 40.0),
                    ship_speed_mps=1e-9)
    s = dyn.initial(p)
    closest = np.inf
    for _ in range(2000):
        moved = reference.propagate(p, s.ft, s.attacker, s.gamma, s.los, np.zeros(2))
        s = dyn.WorldState(tick=s.tick + 1, ship=s.ship, honeypot=s.honeypot, ft=moved.ft,
                           ft_heading=s.ft_heading, attacker=moved.attacker,
                           gamma=moved.gamma, los=moved.los)
        closest = min(closest, float(np.hypot(*s.attacker[0, 0])))
    # One step covers 30.6 m: an intercept is a pass within one step length.
    assert closest < p.dt_s * p.attacker_speed_mps


def test_pn_holds_course_on_a_collision_line() -> None:
    p = WorldParams(n_agents=1)
    s = dyn.initial(p)
    moved = reference.propagate(p, s.ft, s.attacker, s.gamma, s.los, np.zeros(2))
    np.testing.assert_allclose(moved.gamma, s.gamma, atol=1e-12)


def test_step_moves_ft_by_heading() -> None:
    p = WorldParams()
    s = dyn.initial(p, batch=2)
    h = np.array([[0, 9, 18, 27], [9, 9, 9, 9]])
    s1 = advance(p, s, h)
    ds = p.dt_s * p.ship_speed_mps
    np.testing.assert_allclose(s1.ft[0], [[ds, 0], [0, ds], [-ds, 0], [0, -ds]], atol=1e-12)
    np.testing.assert_allclose(s1.ship, [[0, ds], [0, ds]])
    np.testing.assert_allclose(s1.honeypot - s.honeypot, [[0, ds / 2]] * 2)
    assert s1.tick == 1
    # Inputs are not mutated.
    assert np.all(s.ft == 0.0)


def test_batch_rows_are_independent() -> None:
    p = WorldParams()
    s = dyn.initial(p, batch=2)
    rng = np.random.default_rng(0)
    for _ in range(50):
        s = advance(p, s, rng.integers(0, 36, size=(2, 4)))
    one = dyn.initial(p, batch=1)
    rng = np.random.default_rng(0)
    for _ in range(50):
        one = advance(p, one, rng.integers(0, 36, size=(2, 4))[:1])
    assert np.array_equal(one.attacker[0], s.attacker[0])


def test_counterfactual_of_the_played_heading_is_bit_identical() -> None:
    """The learner's look-ahead under the heading played is the state the world reaches,
    bit for bit (the reward of eq. (2) at ``a`` is the one received)."""
    p = WorldParams()
    s = dyn.initial(p, batch=2)
    rng = np.random.default_rng(1)
    for _ in range(30):
        s = advance(p, s, rng.integers(0, 36, size=(2, 4)))
    look = start(LearnerParams(), p, s, np.arange(4)).lookahead
    h = rng.integers(0, 36, size=(2, 4))
    s1 = advance(p, s, h)
    for name in ("ft", "attacker", "gamma", "los"):
        ahead = getattr(look, name)
        pick = np.take_along_axis(ahead, h.reshape(h.shape + (1,) * (ahead.ndim - 2)), axis=2)
        assert np.array_equal(pick[:, :, 0], getattr(s1, name)), name


def test_episode_ends_when_attackers_pass() -> None:
    p = WorldParams()
    s = dyn.initial(p)
    assert not dyn.attackers_passed(p, s).any()
    north = np.full((1, 4), 9)
    for _ in range(p.max_ticks):
        s = advance(p, s, north)
        if dyn.attackers_passed(p, s).all():
            break
    # 18 km at ≈306 m/s (the ship recedes a little): about a minute.
    assert 55.0 < s.tick * p.dt_s < 65.0


def test_params_reject_bad_values() -> None:
    with pytest.raises(ValueError, match="spread_deg"):
        WorldParams(spread_deg=-1.0)
    with pytest.raises(ValueError, match="curved_heading_error_deg"):
        WorldParams(curved_heading_error_deg=(50.0, 40.0))
    with pytest.raises(ValueError, match="extra"):
        WorldParams(bogus=1)  # type: ignore[call-arg]


def test_ft_velocities_come_from_the_table_bit_for_bit() -> None:
    """The cached table gives what ``fᵢ·v·(cos θ, sin θ)`` computes, for any speed factors."""
    params = WorldParams(speed_factors=(0.6, 1.0, 1.3, 1.0))
    headings = np.random.default_rng(0).integers(0, params.n_headings, (50, 4))
    speed = params.ship_speed_mps * params.ft_speed_factors[:, None]
    expected = speed * unit(dyn.heading_angles(params)[headings])
    assert np.array_equal(dyn.ft_velocity(params, headings), expected)
