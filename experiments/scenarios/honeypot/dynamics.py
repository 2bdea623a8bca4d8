"""The Honeypot Ambush's state and what is read off it, as pure, vectorised functions.

In the manner of a functional environment: :func:`initial` builds a :class:`WorldState`
for a batch of ``B`` independent episodes (seeds) of ``N`` decoy/FT/attacker triples;
:func:`~experiments.scenarios.honeypot.world_kernels.step` advances it by one tick given
every FT's heading index. The functions here read a state: the miss distances, the range
gate, the field of view, whether the attackers have passed their FTs. Nothing here draws
random numbers, does I/O or knows about agents or networks.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from experiments.scenarios.honeypot.geometry import (
    F64,
    MissModel,
    bearing_point,
    dot,
    in_fov,
    miss_distance,
    range_gate,
    unit,
    wrap,
)
from experiments.scenarios.honeypot.world_params import WorldParams

I64 = NDArray[np.int64]


@dataclass(frozen=True, slots=True)
class WorldState:
    """The state of ``B`` episodes at one tick. Arrays are never mutated in place.

    Attributes:
        tick: ticks elapsed since the start (time = tick · Δt).
        ship: HVA positions ``(B, 2)``.
        honeypot: honeypot centres ``(B, 2)``.
        ft: false-target positions ``(B, N, 2)``.
        ft_heading: current FT heading indices ``(B, N)`` into the heading table.
        attacker: attacker positions ``(B, N, 2)``; attacker i chases FT i.
        gamma: attacker headings γ ``(B, N)`` (rad).
        los: attacker lines of sight λ to their FTs ``(B, N)`` (rad), as of the last step.
    """

    tick: int
    ship: F64
    honeypot: F64
    ft: F64
    ft_heading: I64
    attacker: F64
    gamma: F64
    los: F64

    @property
    def batch(self) -> int:
        """Number of episodes ``B``."""
        return int(self.ft.shape[0])

    @property
    def n_agents(self) -> int:
        """Number of triples ``N``."""
        return int(self.ft.shape[1])

    def rows(self, episodes: Sequence[int]) -> WorldState:
        """The batch of ``episodes`` (a copy; one may be taken more than once)."""
        return WorldState(tick=self.tick, ship=self.ship[episodes],
                          honeypot=self.honeypot[episodes], ft=self.ft[episodes],
                          ft_heading=self.ft_heading[episodes],
                          attacker=self.attacker[episodes], gamma=self.gamma[episodes],
                          los=self.los[episodes])


@dataclass(frozen=True, slots=True)
class Propagation:
    """An FT and its attacker one step ahead, for one or many candidate headings.

    Shapes are those of the state's arrays with the candidate headings on a trailing axis.
    """

    ft: F64
    attacker: F64
    gamma: F64
    los: F64


@functools.cache
def heading_angles(params: WorldParams) -> F64:
    """Heading table ``θ_k = k · 2π/K`` for ``k = 0 … K−1`` (rad from +x)."""
    angles: F64 = np.arange(params.n_headings, dtype=np.float64) * params.heading_step_rad
    angles.setflags(write=False)
    return angles


@functools.cache
def heading_steps(params: WorldParams) -> F64:
    """One tick of FT motion per heading, ``Δt·v·(cos θ_k, sin θ_k)``, shape ``(K, 2)``."""
    steps: F64 = (params.dt_s * params.ship_speed_mps) * unit(heading_angles(params))
    steps.setflags(write=False)
    return steps


@functools.cache
def ft_steps(params: WorldParams) -> F64:
    """One tick of each decoy's FT motion per heading, its speed factor times
    :func:`heading_steps`, shape ``(N, K, 2)`` (exactly those for a homogeneous team)."""
    steps: F64 = heading_steps(params)[None, :, :] * params.ft_speed_factors[:, None, None]
    steps.setflags(write=False)
    return steps


def ship_velocity(params: WorldParams) -> F64:
    """The HVA's constant velocity (due North)."""
    return np.array([0.0, params.ship_speed_mps])


@functools.cache
def ft_velocities(params: WorldParams) -> F64:
    """Each decoy's FT velocity per heading, ``fᵢ·v·(cos θ_k, sin θ_k)``, ``(N, K, 2)``."""
    speed = params.ship_speed_mps * params.ft_speed_factors
    table: F64 = speed[:, None, None] * unit(heading_angles(params))[None, :, :]
    table.setflags(write=False)
    return table


def ft_velocity(params: WorldParams, heading: I64) -> F64:
    """FT velocities ``fᵢ·v·(cos θ, sin θ)`` for heading indices ``(..., N)`` (``fᵢ``: decoy
    i's speed factor), from :func:`ft_velocities`."""
    velocity: F64 = ft_velocities(params)[np.arange(params.n_agents), heading]
    return velocity


def attacker_velocity(params: WorldParams, gamma: F64) -> F64:
    """Attacker velocities ``Vₘ·(cos γ, sin γ)``."""
    return params.attacker_speed_mps * unit(gamma)


def nearest_heading(params: WorldParams, angle_deg: float) -> int:
    """Index of the table heading nearest to ``angle_deg`` (degrees from +x)."""
    k = round(math.radians(angle_deg) / params.heading_step_rad)
    return int(k % params.n_headings)


def honeypot_bearing_deg(params: WorldParams) -> float:
    """Compass bearing of the honeypot from the ship at t = 0.

    ``lateral`` (default): perpendicular to the attack axis, on the side behind the ship
    (the more southerly of ``bearing ± 90°``; East on a tie). For the paper's attack from
    the SW it is the SE, "diagonally behind, opposite the attackers"; for the attack from
    the NE it is the SE too, where the FTs can reach it while the range gate holds them.
    ``opposite`` / ``same``: SE or SW, on the East–West side opposite the attackers' or on
    the same side (read literally, ``opposite`` puts the front scenario's honeypot on the
    attack axis, which the range gate forbids approaching while the HVA is in the FOV).
    """
    if params.honeypot_bearing_deg is not None:
        return params.honeypot_bearing_deg
    b = params.bearing_deg
    if params.honeypot_side == "lateral":
        candidates = ((b + 90.0) % 360.0, (b - 90.0) % 360.0)
        return min(candidates, key=lambda c: (round(math.cos(math.radians(c)), 12),
                                              -math.sin(math.radians(c))))
    # An attack from due North or South counts as from the West: "opposite" is East.
    attackers_east = 1.0 if math.sin(math.radians(b)) > 1e-12 else -1.0
    side = -attackers_east if params.honeypot_side == "opposite" else attackers_east
    return 180.0 - 45.0 * side


def initial(params: WorldParams, batch: int = 1) -> WorldState:
    """The state at t = 0 for ``batch`` identical episodes.

    The FTs sit on the HVA at the origin heading ``initial_ft_heading_deg``; attacker i
    stands at ``initial_range_m`` on a bearing spread evenly over ``spread_deg`` about the
    attack bearing, pointing at its FT (plus the heading error in the ``curved`` scenario).
    """
    n = params.n_agents
    offsets = np.linspace(-0.5, 0.5, n) * params.spread_deg if n > 1 else np.zeros(1)
    attacker = bearing_point(params.bearing_deg + offsets, params.initial_range_m)
    ft = np.zeros((n, 2))
    rel = ft - attacker
    los = np.arctan2(rel[:, 1], rel[:, 0])
    gamma = los.copy()
    if params.scenario == "curved":
        lo, hi = params.curved_heading_error_deg
        errors = np.linspace(lo, hi, n) if n > 1 else np.array([lo])
        gamma = wrap(gamma + params.curved_error_sign * np.radians(errors))
    hp = bearing_point(honeypot_bearing_deg(params), params.honeypot_distance_m)
    k0 = nearest_heading(params, params.initial_ft_heading_deg)
    return WorldState(
        tick=0,
        ship=np.zeros((batch, 2)),
        honeypot=np.broadcast_to(hp, (batch, 2)).copy(),
        ft=np.zeros((batch, n, 2)),
        ft_heading=np.full((batch, n), k0, dtype=np.int64),
        attacker=np.broadcast_to(attacker, (batch, n, 2)).copy(),
        gamma=np.broadcast_to(gamma, (batch, n)).copy(),
        los=np.broadcast_to(los, (batch, n)).copy(),
    )


def miss(params: WorldParams, model: MissModel, state: WorldState) -> F64:
    """Predicted miss distance ``dᵢ`` of every attacker ``(B, N)`` under ``model``."""
    return miss_distance(
        model,
        state.ship[:, None, :],
        ship_velocity(params),
        state.attacker,
        state.gamma,
        params.attacker_speed_mps,
        state.ft,
    )


def gate(state: WorldState) -> F64:
    """Range-gate offsets ``Dᵢ`` of every FT ``(B, N)``."""
    return range_gate(state.ship[:, None, :], state.attacker, state.ft)


def boresight(params: WorldParams, attacker: F64, gamma: F64, ft: F64) -> F64:
    """Seeker axes: the attacker's velocity, or its line of sight to its FT."""
    if params.boresight == "velocity":
        return unit(gamma)
    return ft - attacker


def ship_in_fov(params: WorldParams, state: WorldState) -> NDArray[np.bool_]:
    """Whether the HVA is inside each attacker's field of view ``(B, N)``."""
    axis = boresight(params, state.attacker, state.gamma, state.ft)
    return in_fov(
        state.ship[:, None, :], state.attacker, axis, math.radians(params.fov_half_angle_deg)
    )


def attackers_passed(params: WorldParams, state: WorldState) -> NDArray[np.bool_]:
    """Whether each attacker has passed its closest approach to its FT ``(B, N)``.

    True once the FT–attacker range is opening: ``(pᵢ − pₘ)·(vᵢ − vₘ) > 0``.
    """
    rel = state.ft - state.attacker
    rel_vel = ft_velocity(params, state.ft_heading) - attacker_velocity(params, state.gamma)
    result: NDArray[np.bool_] = dot(rel, rel_vel) > 0.0
    return result


def in_honeypot(params: WorldParams, state: WorldState) -> NDArray[np.bool_]:
    """Whether each FT is inside the honeypot disc ``(B, N)``."""
    d = state.ft - state.honeypot[:, None, :]
    result: NDArray[np.bool_] = np.hypot(d[..., 0], d[..., 1]) <= 0.5 * params.honeypot_diameter_m
    return result


def decoy_positions(params: WorldParams, state: WorldState) -> F64:
    """Decoy positions on the segment FT → attacker, ``decoy_offset_m`` from the FT."""
    rel = state.attacker - state.ft
    length = np.hypot(rel[..., 0], rel[..., 1])[..., None]
    return state.ft + params.decoy_offset_m * rel / np.where(length > 0.0, length, 1.0)
