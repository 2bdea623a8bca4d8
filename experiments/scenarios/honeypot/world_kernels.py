"""The Honeypot Ambush's step, compiled: the one implementation of the model's tick.

One step (SCENARIO, "One step", items 2–3), for a batch of ``B`` independent episodes:

* the HVA (ship) and the honeypot move North;
* each FT moves ``pᵢ ← pᵢ + Δt·v·(cos aᵢ, sin aᵢ)`` (paper §III-A, FT model);
* each attacker responds to its FT's *new* position by discrete pure proportional
  navigation: ``λ⁺ = atan2(pᵢ(t+1) − pₘ(t))``, ``γ ← γ + N·wrap(λ⁺ − λ)``,
  ``pₘ ← pₘ + Δt·Vₘ·(cos γ, sin γ)``, ``λ ← λ⁺`` (paper §III-A, attacker model).

A world process steps one episode of ``N`` decoys a tick, the in-process runner a batch
of seeds: the same kernels (numba, compiled once per machine and cached on disk), whose
cost is the arithmetic, not forty NumPy calls on arrays of a few elements. The arc
tangent and the attackers' unit headings are NumPy's calls, on arrays of the layout the
learner's look-ahead uses, so that the counterfactual of the heading played is the state
reached bit for bit (tested). A NumPy statement of the same step is kept with the tests
as the reference these kernels are checked against.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np

from experiments.scenarios.honeypot import dynamics as dyn
from experiments.scenarios.honeypot.geometry import unit
from experiments.scenarios.honeypot.world_params import WorldParams

#: How every kernel of decoynet is compiled: machine code cached on disk, the GIL released.
jit = numba.njit(cache=True, nogil=True)


@jit
def wrap(angle: float) -> float:
    """:func:`geometry.wrap` of one angle. ``np.remainder(x, 2π)`` is ``x`` itself
    for ``0 < x < 2π`` (the remainder is exact): the common case skips the division."""
    x = angle + math.pi
    if not 0.0 < x < 2.0 * math.pi:
        x %= 2.0 * math.pi
    return x - math.pi


@jit
def _moved(ft: Any, att: Any, steps: Any, headings: Any) -> Any:
    """Each FT moved by its heading's step, and its offset from its attacker ``(B, N, 2)``:
    the FT model, and the line of sight before its arc tangent."""
    b_count, n = headings.shape
    ft_new, rel = np.empty((b_count, n, 2)), np.empty((b_count, n, 2))
    for b in range(b_count):
        for i in range(n):
            for c in range(2):
                ft_new[b, i, c] = ft[b, i, c] + steps[i, headings[b, i], c]
                rel[b, i, c] = ft_new[b, i, c] - att[b, i, c]
    return ft_new, rel


@jit
def _turned(gamma: Any, los: Any, los_new: Any, nav: float) -> Any:
    """The attackers' headings after pure PN on the new lines of sight ``(B, N)``."""
    gamma_new = np.empty_like(gamma)
    for b in range(gamma.shape[0]):
        for i in range(gamma.shape[1]):
            gamma_new[b, i] = gamma[b, i] + nav * wrap(los_new[b, i] - los[b, i])
    return gamma_new


@jit
def _flown(att: Any, heading: Any, reach: float, speed: float, ft_new: Any,
           velocities: Any, headings: Any, ship: Any, hp: Any, ship_step: float,
           hp_step: float) -> Any:
    """The attackers flown ``reach`` along their unit ``heading``; whether every attacker
    of each episode has passed its FT (:func:`~dynamics.attackers_passed`) ``(B,)``; the
    HVA and the honeypot moved North."""
    b_count, n = headings.shape
    att_new = np.empty_like(att)
    passed = np.ones(b_count, dtype=np.bool_)
    ship_new, hp_new = np.empty((b_count, 2)), np.empty((b_count, 2))
    for b in range(b_count):
        for i in range(n):
            for c in range(2):
                att_new[b, i, c] = att[b, i, c] + reach * heading[b, i, c]
            rx = ft_new[b, i, 0] - att_new[b, i, 0]
            ry = ft_new[b, i, 1] - att_new[b, i, 1]
            vx = velocities[i, headings[b, i], 0] - speed * heading[b, i, 0]
            vy = velocities[i, headings[b, i], 1] - speed * heading[b, i, 1]
            passed[b] &= rx * vx + ry * vy > 0.0
        ship_new[b, 0], ship_new[b, 1] = ship[b, 0] + 0.0, ship[b, 1] + ship_step
        hp_new[b, 0], hp_new[b, 1] = hp[b, 0] + 0.0, hp[b, 1] + hp_step
    return att_new, passed, ship_new, hp_new


@dataclass(frozen=True, slots=True)
class Tables:
    """What the kernels take of one world's parameters (:func:`tables`)."""

    steps: Any  # ft_steps (N, K, 2)
    velocities: Any  # ft_velocities (N, K, 2)
    nav: float
    reach: float
    speed: float
    ship_step: float
    hp_step: float


@functools.cache
def tables(params: WorldParams) -> Tables:
    """The kernels' tables for ``params``; a world keeps them (hashing its parameters on
    every tick would cost a tenth of the step)."""
    ship_step = params.dt_s * params.ship_speed_mps
    return Tables(
        steps=np.ascontiguousarray(dyn.ft_steps(params)),
        velocities=np.ascontiguousarray(dyn.ft_velocities(params)),
        nav=params.nav_constant, reach=params.dt_s * params.attacker_speed_mps,
        speed=params.attacker_speed_mps, ship_step=ship_step,
        hp_step=ship_step * params.honeypot_speed_factor)


def step(t: Tables, state: dyn.WorldState, headings: np.ndarray
         ) -> tuple[dyn.WorldState, np.ndarray]:
    """Every episode of ``state`` one tick later with FT heading indices ``headings``
    ``(B, N)`` int64 (the caller's own: they become the new state's), and whether every
    attacker of each episode has then passed its FT ``(B,)``."""
    ft_new, rel = _moved(state.ft, state.attacker, t.steps, headings)
    los_new = np.arctan2(rel[..., 1], rel[..., 0])
    gamma_new = _turned(state.gamma, state.los, los_new, t.nav)
    attacker, passed, ship, honeypot = _flown(
        state.attacker, unit(gamma_new), t.reach, t.speed, ft_new, t.velocities, headings,
        state.ship, state.honeypot, t.ship_step, t.hp_step)
    return dyn.WorldState(tick=state.tick + 1, ship=ship, honeypot=honeypot, ft=ft_new,
                          ft_heading=headings, attacker=attacker, gamma=gamma_new,
                          los=los_new), passed


def advance(params: WorldParams, state: dyn.WorldState, headings: np.ndarray
            ) -> dyn.WorldState:
    """:func:`step` on the tables of ``params``, for a script or a test (a world keeps its
    tables: looking them up costs a tenth of a step)."""
    return step(tables(params), state, np.array(headings, dtype=np.int64))[0]


def warm_up(params: WorldParams) -> None:
    """Load (or compile) the kernels now: a tick should not pay their first call."""
    state = dyn.initial(params, batch=1)
    step(tables(params), state, state.ft_heading.copy())


if __name__ == "__main__":  # `python -m world_kernels`: compile and cache the kernels now
    warm_up(WorldParams())
