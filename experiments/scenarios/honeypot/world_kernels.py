"""One episode's tick of :mod:`dynamics` compiled: :func:`~dynamics.step` and
:func:`~dynamics.attackers_passed` of a batch of one, operation for operation.

A world process steps one episode of ``N`` decoys a tick: some forty NumPy calls on arrays
of a few elements, whose cost is the calls, not the arithmetic. These kernels (numba,
compiled once per machine and cached on disk) do every floating-point operation of the
NumPy step in the same order, so that the state they reach equals it bit for bit (tested
under every world switch). The arc tangent and the attackers' unit headings stay the NumPy
calls :func:`~dynamics.propagate` makes, on arrays of the same layout: NumPy computes
them with its own SIMD routines, which differ from the C library's in the last bit.

:mod:`dynamics` stays the readable statement of the model and the reference this is
tested against; the honeypot world (:class:`world.HoneypotWorld`) runs this.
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
    """Each FT moved by its heading's step, and its offset from its attacker ``(1, N, 2)``:
    :func:`~experiments.scenarios.honeypot.dynamics.propagate` before its arc tangent."""
    n = ft.shape[1]
    ft_new, rel = np.empty((1, n, 2)), np.empty((1, n, 2))
    for i in range(n):
        for c in range(2):
            ft_new[0, i, c] = ft[0, i, c] + steps[i, headings[0, i], c]
            rel[0, i, c] = ft_new[0, i, c] - att[0, i, c]
    return ft_new, rel


@jit
def _turned(gamma: Any, los: Any, los_new: Any, nav: float) -> Any:
    """The attackers' headings after pure PN on the new lines of sight ``(1, N)``."""
    gamma_new = np.empty_like(gamma)
    for i in range(gamma.shape[1]):
        gamma_new[0, i] = gamma[0, i] + nav * wrap(los_new[0, i] - los[0, i])
    return gamma_new


@jit
def _flown(att: Any, heading: Any, reach: float, speed: float, ft_new: Any,
           velocities: Any, headings: Any, ship: Any, hp: Any, ship_step: float,
           hp_step: float) -> Any:
    """The attackers flown ``reach`` along their unit ``heading``; whether every attacker
    has passed its FT (:func:`~dynamics.attackers_passed`); the HVA and the honeypot
    advanced (:func:`~experiments.scenarios.honeypot.dynamics.advance_ship`)."""
    n = att.shape[1]
    att_new = np.empty_like(att)
    passed = True
    for i in range(n):
        for c in range(2):
            att_new[0, i, c] = att[0, i, c] + reach * heading[0, i, c]
        rx, ry = ft_new[0, i, 0] - att_new[0, i, 0], ft_new[0, i, 1] - att_new[0, i, 1]
        vx = velocities[i, headings[0, i], 0] - speed * heading[0, i, 0]
        vy = velocities[i, headings[0, i], 1] - speed * heading[0, i, 1]
        passed &= rx * vx + ry * vy > 0.0
    ship_new, hp_new = np.empty((1, 2)), np.empty((1, 2))
    ship_new[0, 0], ship_new[0, 1] = ship[0, 0] + 0.0, ship[0, 1] + ship_step
    hp_new[0, 0], hp_new[0, 1] = hp[0, 0] + 0.0, hp[0, 1] + hp_step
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
         ) -> tuple[dyn.WorldState, bool]:
    """:func:`dynamics.step` of one episode (``state.batch == 1``, C-contiguous
    arrays, ``headings`` ``(1, N)`` int64, the caller's own: they become the new state's),
    and whether every attacker has then passed its FT."""
    ft_new, rel = _moved(state.ft, state.attacker, t.steps, headings)
    los_new = np.arctan2(rel[..., 1], rel[..., 0])
    gamma_new = _turned(state.gamma, state.los, los_new, t.nav)
    attacker, passed, ship, honeypot = _flown(
        state.attacker, unit(gamma_new), t.reach, t.speed, ft_new, t.velocities, headings,
        state.ship, state.honeypot, t.ship_step, t.hp_step)
    return dyn.WorldState(tick=state.tick + 1, ship=ship, honeypot=honeypot, ft=ft_new,
                          ft_heading=headings, attacker=attacker, gamma=gamma_new,
                          los=los_new), bool(passed)


def warm_up(params: WorldParams) -> None:
    """Load (or compile) the kernels now: a tick should not pay their first call."""
    state = dyn.initial(params, batch=1)
    step(tables(params), state, state.ft_heading.copy())


if __name__ == "__main__":  # `python -m world_kernels`: compile and cache the kernels now
    warm_up(WorldParams())
