"""World parameters: every quantity of the Honeypot Ambush scenario, validated.

Each field's default is the one given in the scenario specification (SCENARIO.md): values
the paper states, values inferred from its timeline and Table 1, and defaults chosen where
the paper is silent. The ambiguities of the paper are switches, default first.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, model_validator

Scenario = Literal["behind", "front", "curved"]

#: Attack bearing (compass degrees, the direction from the ship to the attackers) for each
#: scenario when ``attack_bearing_deg`` is not given: "behind" is from the SW, "front" from
#: the NE; "curved" attacks from behind with a heading error.
SCENARIO_BEARING_DEG: dict[str, float] = {"behind": 225.0, "front": 45.0, "curved": 225.0}


class WorldParams(BaseModel):
    """Frozen, validated parameters of the world (kinematics, geometry, sensing).

    Coordinates: x = East, y = North, headings in radians from +x. Bearings given in degrees
    are compass bearings (clockwise from North) of a point as seen from the ship.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    n_agents: int = Field(4, ge=1, le=4096, description="decoy/FT/attacker triples")
    dt_s: float = Field(0.1, gt=0.0, le=5.0, description="time step Δt")
    max_time_s: float = Field(120.0, gt=0.0, description="hard cap on an episode's length")

    ship_speed_mps: float = Field(10.28, gt=0.0, description="HVA speed v, due North")
    attacker_speed_mps: float = Field(306.27, gt=0.0, description="attacker speed V_m")
    initial_range_m: float = Field(18_000.0, gt=0.0, description="initial attacker-HVA range")

    scenario: Scenario = Field("behind", description="the paper's geometry: attackers "
                               "behind the HVA, in front of it, or on curved paths")
    attack_bearing_deg: float | None = Field(
        None, description="compass bearing of the attackers' centre; None: scenario default"
    )
    spread_deg: float = Field(
        12.5, ge=0.0, lt=180.0, description="attackers evenly spaced over this sector"
    )
    curved_heading_error_deg: tuple[float, float] = Field(
        (30.0, 45.0), description="'curved': initial heading error off the LOS, min..max"
    )
    curved_error_sign: Literal[1, -1] = Field(
        1, description="'curved': +1 turns the initial heading counter-clockwise of the LOS"
    )
    nav_constant: float = Field(3.0, gt=0.0, description="proportional navigation constant N")

    initial_ft_heading_deg: float = Field(
        90.0, description="initial FT heading, degrees from +x (90 = North)"
    )
    decoy_offset_m: float = Field(100.0, ge=0.0, description="decoy distance from its FT")

    honeypot_distance_m: float = Field(300.0, gt=0.0,
                                       description="honeypot centre's distance from the HVA")
    honeypot_diameter_m: float = Field(50.0, gt=0.0, description="the honeypot's diameter")
    honeypot_speed_factor: float = Field(0.5, ge=0.0, description="honeypot speed / v")
    honeypot_side: Literal["lateral", "opposite", "same"] = Field(
        "lateral",
        description="lateral: behind the ship, perpendicular to the attack axis; opposite / "
        "same: SE or SW, on the East-West side opposite the attackers' or the same",
    )
    honeypot_bearing_deg: float | None = Field(
        None, description="compass bearing of the honeypot at t = 0; None: from honeypot_side"
    )

    gate_m: float = Field(50.0, gt=0.0, description="range-gate threshold λ")
    gate_sides: Literal["two_sided", "one_sided"] = Field(
        "two_sided", description="two-sided |D| ≤ λ or one-sided D ≤ λ"
    )
    fov_half_angle_deg: float = Field(3.7, gt=0.0, lt=180.0, description="seeker FOV half-angle")
    fov_boresight: Literal["velocity", "line_of_sight"] | None = Field(
        None,
        description="FOV axis: the attacker's velocity, or its line of sight to its FT; None: "
        "the scenario's (velocity; line of sight for 'curved', whose seekers track the FT "
        "while the airframe curves)",
    )

    n_headings: int = Field(36, ge=4, le=3600, description="headings evenly spaced over 2π")
    turn_limit_deg: float = Field(90.0, gt=0.0, le=180.0, description="max heading change")
    speed_factors: tuple[float, ...] | None = Field(
        None, description="heterogeneous decoys: each FT's speed as a multiple of the HVA's "
        "v, decoy 0 first (None: every FT at v, the paper's)")
    turn_limits_deg: tuple[float, ...] | None = Field(
        None, description="heterogeneous decoys: each decoy's max heading change, decoy 0 "
        "first (None: turn_limit_deg for every decoy)")
    sensing_sigma_m: float = Field(
        0.0, ge=0.0, le=10_000.0, description="noisy sensing: std of the Gaussian noise on "
        "each coordinate of the HVA's and its attacker's positions as a decoy senses them "
        "(0: exact, the paper's)")
    sensing_sigma_deg: float = Field(
        0.0, ge=0.0, le=180.0, description="noisy sensing: std of the Gaussian noise on its "
        "attacker's heading and line of sight as a decoy senses them (0: exact, the "
        "paper's)")

    @model_validator(mode="after")
    def _check(self) -> WorldParams:
        lo, hi = self.curved_heading_error_deg
        if not 0.0 <= lo <= hi < 90.0:
            raise ValueError(
                f"curved_heading_error_deg must satisfy 0 <= min <= max < 90, got {(lo, hi)}"
            )
        if self.honeypot_diameter_m >= 2 * self.honeypot_distance_m:
            raise ValueError("honeypot_diameter_m must be smaller than 2 * honeypot_distance_m")
        for name, values, top in (("speed_factors", self.speed_factors, 10.0),
                                  ("turn_limits_deg", self.turn_limits_deg, 180.0)):
            if values is not None and (len(values) != self.n_agents
                                       or not all(0.0 < v <= top for v in values)):
                raise ValueError(f"{name} needs one value in (0, {top:g}] per decoy "
                                 f"({self.n_agents}), got {list(values)}")
        return self

    @property
    def noisy_sensing(self) -> bool:
        """Whether decoys sense with noise (:mod:`experiments.scenarios.honeypot.sensing`)."""
        return self.sensing_sigma_m > 0.0 or self.sensing_sigma_deg > 0.0

    @property
    def ft_speed_factors(self) -> NDArray[np.float64]:
        """Each FT's speed as a multiple of v ``(N,)`` (ones for a homogeneous team)."""
        return np.asarray(self.speed_factors or (1.0,) * self.n_agents, dtype=np.float64)

    @property
    def turn_windows(self) -> NDArray[np.int64]:
        """Each decoy's largest feasible heading change, in heading steps ``(N,)``."""
        limits = self.turn_limits_deg or (self.turn_limit_deg,) * self.n_agents
        return np.array([self._steps_within(x) for x in limits], dtype=np.int64)

    def _steps_within(self, limit_deg: float) -> int:
        """The heading steps a turn of at most ``limit_deg`` spans."""
        return math.floor(math.radians(limit_deg) / self.heading_step_rad + 1e-9)

    @property
    def bearing_deg(self) -> float:
        """Compass bearing of the attackers' centre, resolved from the scenario."""
        if self.attack_bearing_deg is not None:
            return self.attack_bearing_deg
        return SCENARIO_BEARING_DEG[self.scenario]

    @property
    def boresight(self) -> Literal["velocity", "line_of_sight"]:
        """The seeker axis, resolved from the scenario."""
        if self.fov_boresight is not None:
            return self.fov_boresight
        return "line_of_sight" if self.scenario == "curved" else "velocity"

    @property
    def heading_step_rad(self) -> float:
        """Angle between neighbouring headings."""
        return 2.0 * math.pi / self.n_headings

    @property
    def turn_window(self) -> int:
        """Largest feasible heading change, in heading steps."""
        return self._steps_within(self.turn_limit_deg)

    @property
    def max_ticks(self) -> int:
        """Number of ticks after which an episode is cut."""
        return math.ceil(self.max_time_s / self.dt_s - 1e-9)
