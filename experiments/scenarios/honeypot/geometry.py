"""Pure planar geometry on arrays with any leading batch shape.

Every function broadcasts over leading axes; points and vectors are ``(..., 2)`` arrays of
float64 (x = East, y = North). Norms go through :func:`norm` (``np.hypot``) everywhere, so
that the same quantity computed in two places is bit-identical.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]
MissModel = Literal["velocity_line", "los_line", "closest_approach"]


def norm(v: F64) -> F64:
    """Euclidean length of ``(..., 2)`` vectors."""
    return np.hypot(v[..., 0], v[..., 1])


def cross(a: F64, b: F64) -> F64:
    """Planar cross product ``aₓb_y − a_yb_x``."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def dot(a: F64, b: F64) -> F64:
    """Planar dot product."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1]


def unit(angle: F64) -> F64:
    """Unit vectors ``(cos a, sin a)`` of shape ``angle.shape + (2,)``."""
    out = np.empty((*np.shape(angle), 2))
    np.cos(angle, out=out[..., 0])
    np.sin(angle, out=out[..., 1])
    return out


def wrap(angle: F64) -> F64:
    """Wrap angles to ``[−π, π)``."""
    return np.remainder(angle + math.pi, 2.0 * math.pi) - math.pi


def bearing_point(bearing_deg: F64 | float, range_m: float) -> F64:
    """Point at a compass bearing (clockwise from North) and range from the origin."""
    b = np.radians(np.asarray(bearing_deg, dtype=np.float64))
    return np.stack((range_m * np.sin(b), range_m * np.cos(b)), axis=-1)


def line_miss(target: F64, origin: F64, direction: F64) -> F64:
    """Predicted miss distance of a straight path from ``origin`` along unit ``direction``.

    The perpendicular distance from ``target`` to the path when the target lies ahead
    (``r·ĝ > 0``), else the current range ``‖r‖`` (SCENARIO, step 4).
    """
    r = target - origin
    return np.where(dot(r, direction) > 0.0, np.abs(cross(r, direction)), norm(r))


def closest_approach(target: F64, target_vel: F64, origin: F64, origin_vel: F64) -> F64:
    """Relative-motion closest approach of two points moving at constant velocity.

    With ``r`` the relative position and ``w`` the relative velocity of the target seen from
    the origin, the time of closest approach is ``τ = −r·w / ‖w‖²``; the miss is
    ``‖r + τw‖`` if ``τ > 0``, else the current range.
    """
    r = target - origin
    w = target_vel - origin_vel
    ww = dot(w, w)
    tau = np.where(ww > 0.0, -dot(r, w) / np.where(ww > 0.0, ww, 1.0), 0.0)
    ahead = r + np.maximum(tau, 0.0)[..., None] * w
    return norm(ahead)


def miss_distance(
    model: MissModel,
    ship: F64,
    ship_vel: F64,
    attacker: F64,
    attacker_gamma: F64,
    attacker_speed_mps: float,
    ft: F64,
) -> F64:
    """Predicted miss distance ``d`` of an attacker with respect to the ship.

    Args:
        model: ``velocity_line`` (perpendicular distance to the straight path along the
            attacker's velocity), ``los_line`` (along its line of sight to its FT), or
            ``closest_approach`` (relative motion of ship and attacker).
        ship: ship positions, broadcastable against ``attacker``.
        ship_vel: ship velocity.
        attacker: attacker positions ``(..., 2)``.
        attacker_gamma: attacker headings (rad).
        attacker_speed_mps: attacker speed.
        ft: the attacker's false-target positions (used by ``los_line``).
    """
    if model == "velocity_line":
        return line_miss(ship, attacker, unit(attacker_gamma))
    if model == "los_line":
        los = ft - attacker
        return line_miss(ship, attacker, los / norm(los)[..., None])
    vel = attacker_speed_mps * unit(attacker_gamma)
    return closest_approach(ship, ship_vel, attacker, vel)


def range_gate(ship: F64, attacker: F64, ft: F64) -> F64:
    """Range-gate offset ``D = ‖p_m − p_i‖ − ‖p_m − p_s‖`` (paper §III-A (ii))."""
    return norm(attacker - ft) - norm(attacker - ship)


def in_fov(ship: F64, attacker: F64, boresight: F64, half_angle_rad: float) -> NDArray[np.bool_]:
    """Whether the ship lies inside the seeker cone of ``half_angle_rad`` about ``boresight``.

    ``boresight`` is a direction vector (any length) per attacker.
    """
    r = ship - attacker
    angle = np.abs(np.arctan2(cross(boresight, r), dot(boresight, r)))
    result: NDArray[np.bool_] = angle <= half_angle_rad
    return result
