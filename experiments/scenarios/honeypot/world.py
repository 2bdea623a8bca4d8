"""The Honeypot Ambush as a :class:`~world.protocol.World`: the dynamics of
:mod:`dynamics` for one episode at a time, and the scenario's payloads.

Decoy i senses the HVA (ship), the honeypot, its own FT and its own attacker, nothing of
the other decoys; it steers its FT by a heading index. A decoy whose action is late or
missing keeps its FT's heading. The episode ends when every attacker has passed its FT,
or at ``max_time_s``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from agents.seeding import run_seeds
from comms.payload import Field, Payload, Schema
from experiments.scenarios.honeypot import dynamics as dyn
from experiments.scenarios.honeypot import sensing
from experiments.scenarios.honeypot.world_params import WorldParams

SCHEMA_NAME = "honeypot"
SCHEMA_VERSION = 1

_VEC = Field("f", (2,))
_SCALAR = Field("f")


def schema(params: WorldParams) -> Schema:
    """The honeypot's payloads for a world with ``params`` (headings ``0 … K−1``)."""
    heading = Field("i", (), 0, params.n_headings)
    own = {"ft": _VEC, "heading": heading, "attacker": _VEC, "gamma": _SCALAR,
           "los": _SCALAR}
    return Schema(
        name=SCHEMA_NAME, version=SCHEMA_VERSION,
        obs={"ship": _VEC, "honeypot": _VEC, **own},
        action={"heading": heading},
        share={**own, "position": _VEC},
        report={"reward": _SCALAR, "max_avg_regret": _SCALAR, "fallback": Field("b")},
        record={name: _SCALAR for name in RECORD_COLUMNS} | {"ft_heading": Field("i"),
                                                             "ft_heading_deg": _SCALAR},
    )


#: What the world records of each decoy per tick, in this order: the raw state, from which
#: every derived quantity (miss distance, range gate, FOV) is recomputed when read.
RECORD_COLUMNS: tuple[str, ...] = (
    "ship_x", "ship_y", "honeypot_x", "honeypot_y", "ft_x", "ft_y", "ft_heading",
    "attacker_x", "attacker_y", "gamma", "los",
)


def decoy_position(ft: NDArray[np.float64], attacker: NDArray[np.float64],
                   offset_m: float) -> NDArray[np.float64]:
    """The decoy on the segment FT → attacker, ``offset_m`` from its FT."""
    (fx, fy), (ax, ay) = ft.tolist(), attacker.tolist()
    dx, dy = ax - fx, ay - fy
    length = math.hypot(dx, dy)
    if length == 0.0:
        return np.array((fx, fy))
    return np.array((fx + offset_m * dx / length, fy + offset_m * dy / length))


class HoneypotWorld:
    """One Honeypot Ambush episode at a time: a batch of one of :mod:`dynamics`' state,
    stepped by :mod:`experiments.scenarios.honeypot.world_kernels`."""

    def __init__(self, params: WorldParams) -> None:
        self.params = params
        self.schema = schema(params)
        self.n_agents = params.n_agents
        self.dt_s = params.dt_s
        self._initial = dyn.initial(params, batch=1)
        self.state = self._initial
        self._passed = False  # whether every attacker has passed its FT
        self._noise: NDArray[np.float64] | None = None
        from experiments.scenarios.honeypot import (
            world_kernels as compiled,  # numba: loaded by the processes that step a world only
        )

        compiled.warm_up(params)
        self._step, self._tables = compiled.step, compiled.tables(params)

    @property
    def tick(self) -> int:
        """Ticks since the episode began."""
        return self.state.tick

    def reset(self, seed: int) -> None:
        """Back to t = 0; the episode's sensing noise, if the decoys sense with noise (the
        dynamics draw nothing: the rest of the randomness is the agents')."""
        self.state = self._initial
        self._passed = bool(dyn.attackers_passed(self.params, self.state).all())
        self._noise = sensing.draws(self.params, run_seeds(seed, self.n_agents).world)

    def observe(self, agent: int) -> Payload:
        """What decoy ``agent`` senses: the HVA, the honeypot, its FT and its attacker
        (with noise: :mod:`experiments.scenarios.honeypot.sensing`)."""
        s = self.state
        obs: Payload = {
            "ship": s.ship[0], "honeypot": s.honeypot[0], "ft": s.ft[0, agent],
            "heading": int(s.ft_heading[0, agent]), "attacker": s.attacker[0, agent],
            "gamma": float(s.gamma[0, agent]), "los": float(s.los[0, agent])}
        if self._noise is not None:
            ship, attacker, gamma, los = sensing.sensed(
                s.ship[0], s.attacker[0, agent], s.gamma[0, agent], s.los[0, agent],
                self._noise[s.tick, agent])
            obs |= {"ship": ship, "attacker": attacker, "gamma": float(gamma),
                    "los": float(los)}
        return obs

    def step(self, actions: Sequence[Payload | None]) -> None:
        """Every FT takes its decoy's heading (a late decoy's FT keeps its own)."""
        headings = self.state.ft_heading.copy()
        for i, action in enumerate(actions):
            if action is not None:
                headings[0, i] = action["heading"]
        self.state, passed = self._step(self._tables, self.state, headings)
        self._passed = bool(passed[0])

    def done(self) -> bool:
        """Every attacker has passed its FT, or the episode hit ``max_time_s``."""
        return self.state.tick >= self.params.max_ticks or self._passed

    def record(self) -> dict[str, NDArray[np.generic]]:
        """The raw state of every decoy's triple at this tick."""
        s, n = self.state, self.n_agents
        (sx, sy), (hx, hy) = s.ship[0].tolist(), s.honeypot[0].tolist()
        return {"ship_x": np.full(n, sx), "ship_y": np.full(n, sy),
                "honeypot_x": np.full(n, hx), "honeypot_y": np.full(n, hy),
                "ft_x": s.ft[0, :, 0], "ft_y": s.ft[0, :, 1],
                "ft_heading": s.ft_heading[0],
                "ft_heading_deg": s.ft_heading[0] * (360.0 / self.params.n_headings),
                "attacker_x": s.attacker[0, :, 0],
                "attacker_y": s.attacker[0, :, 1], "gamma": s.gamma[0], "los": s.los[0]}
