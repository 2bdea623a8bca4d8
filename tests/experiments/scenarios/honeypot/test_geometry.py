"""Geometry against hand-worked configurations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from experiments.scenarios.honeypot.geometry import (
    bearing_point,
    closest_approach,
    in_fov,
    line_miss,
    miss_distance,
    range_gate,
    unit,
    wrap,
)


def test_line_miss_is_perpendicular_distance_when_target_ahead() -> None:
    # Attacker at origin flying +x; ship at (100, 30): 30 m off the path, ahead.
    d = line_miss(np.array([100.0, 30.0]), np.zeros(2), np.array([1.0, 0.0]))
    assert d == pytest.approx(30.0)


def test_line_miss_is_range_when_target_behind() -> None:
    d = line_miss(np.array([-40.0, 30.0]), np.zeros(2), np.array([1.0, 0.0]))
    assert d == pytest.approx(50.0)


def test_closest_approach_moves_both() -> None:
    # Ship at (0, 100) moving +y at 10; attacker at origin moving +x at 10:
    # r = (0, 100), w = (-10, 10), r·w > 0 — opening, so the current range is the miss.
    d = closest_approach(np.array([0.0, 100.0]), np.array([0.0, 10.0]),
                         np.zeros(2), np.array([10.0, 0.0]))
    assert d == pytest.approx(100.0)
    d2 = closest_approach(np.array([0.0, 100.0]), np.array([0.0, -10.0]),
                          np.zeros(2), np.array([10.0, 0.0]))
    # w = (-10, -10), τ = 1000/200 = 5, r + τw = (-50, 50)
    assert d2 == pytest.approx(math.hypot(50.0, 50.0))


def test_miss_models_agree_on_a_head_on_geometry() -> None:
    ship = np.array([1000.0, 20.0])
    att = np.zeros(2)
    gamma = np.array(0.0)
    ft = np.array([1000.0, 0.0])
    vel = miss_distance("velocity_line", ship, np.zeros(2), att, gamma, 300.0, ft)
    los = miss_distance("los_line", ship, np.zeros(2), att, gamma, 300.0, ft)
    ca = miss_distance("closest_approach", ship, np.zeros(2), att, gamma, 300.0, ft)
    assert vel == pytest.approx(20.0)
    assert los == pytest.approx(20.0)
    assert ca == pytest.approx(20.0)


def test_range_gate_sign() -> None:
    att = np.zeros(2)
    ship = np.array([1000.0, 0.0])
    assert range_gate(ship, att, np.array([1030.0, 0.0])) == pytest.approx(30.0)
    assert range_gate(ship, att, np.array([960.0, 0.0])) == pytest.approx(-40.0)
    # Same range, other bearing: D = 0.
    assert range_gate(ship, att, np.array([0.0, 1000.0])) == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize(
    ("angle_deg", "inside"), [(0.0, True), (3.6, True), (3.8, False), (-3.8, False), (180.0, False)]
)
def test_fov_edges(angle_deg: float, inside: bool) -> None:
    ship = 1000.0 * unit(np.radians(np.array(angle_deg)))
    assert bool(in_fov(ship, np.zeros(2), np.array([1.0, 0.0]), math.radians(3.7))) is inside


def test_fov_boresight_length_does_not_matter() -> None:
    ship = np.array([1000.0, 50.0])
    a = in_fov(ship, np.zeros(2), np.array([1.0, 0.0]), math.radians(3.7))
    b = in_fov(ship, np.zeros(2), np.array([1e-3, 0.0]), math.radians(3.7))
    assert a == b


def test_wrap_range() -> None:
    x = np.linspace(-20.0, 20.0, 1001)
    w = wrap(x)
    assert np.all(w >= -math.pi)
    assert np.all(w < math.pi)
    assert np.allclose(np.cos(w), np.cos(x))
    assert np.allclose(np.sin(w), np.sin(x))


def test_bearing_point_compass() -> None:
    np.testing.assert_allclose(bearing_point(0.0, 10.0), [0.0, 10.0], atol=1e-12)
    np.testing.assert_allclose(bearing_point(90.0, 10.0), [10.0, 0.0], atol=1e-12)
    sw = bearing_point(225.0, 10.0)
    assert sw[0] < 0 and sw[1] < 0
