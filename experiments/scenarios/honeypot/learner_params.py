"""Learner parameters: the reward, the discount and every reading of Algorithm 1."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from agents.regret import Rho

Reward = Literal["cooperative", "non_cooperative"]


class LearnerParams(BaseModel):
    """Frozen, validated parameters of one team of decoy learners.

    The switches are the ambiguities that SCENARIO.md lists, default first.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    reward: Reward = Field(
        "cooperative",
        description="eq. (2) team reward, or the baseline's own miss distance",
    )
    rho: Rho = Field(
        None, description="regret discount ρ of eq. (4); None: ρ_t = 1/t (eq. (3))"
    )
    rho_adaptive: bool = Field(
        False, description="ρ chosen online from the learner's own regrets: the tracking "
        "signal |Ē|/Ā of its regret innovations (Trigg & Leach 1967), never below 1/t; "
        "rho must then be None")
    rho_smoothing: float = Field(
        0.1, gt=0.0, le=1.0, description="adaptive ρ: smoothing φ of Ē and Ā")
    variant: Literal["rm", "rm_plus"] = Field(
        "rm", description="regret matching, or regret matching+ (regrets clipped at 0)"
    )
    w1: float = Field(20.0, ge=0.0, description="weight of the FT separation term")
    w2: float = Field(20.0, ge=0.0, description="weight of the distance to the honeypot")
    miss: Literal["velocity_line", "los_line", "closest_approach"] = Field(
        "velocity_line", description="miss distance in the cooperative reward"
    )
    noncoop_miss: Literal["closest_approach", "velocity_line"] = Field(
        "closest_approach", description="miss distance of the non-cooperative baseline"
    )
    regret_domain: Literal["action_set", "all"] = Field(
        "action_set",
        description="regrets live on the current action set (reset on leaving it), or on "
        "every heading for all time",
    )
    rho_clock: Literal["per_heading", "global"] = Field(
        "per_heading",
        description="under ρ_t = 1/t: t counts per heading since it entered the set, or "
        "globally",
    )
    decay: Literal["all", "others"] = Field(
        "all", description="eq. (4) decays every heading, or only those not played"
    )
    positive_test: Literal["average", "instant"] = Field(
        "average", description="Algorithm 1 step 7 tests R̄ > 0, or the instant R > 0"
    )
    initial_policy: Literal["uniform", "dirichlet"] = Field(
        "uniform", description="initial policy over the feasible headings"
    )
    peer_estimate: Literal["last", "dead_reckoning"] = Field(
        "last", description="a silent peer: its last state as heard, or extrapolated along "
        "its last heading and speed"
    )

    @model_validator(mode="after")
    def _one_discount(self) -> LearnerParams:
        if self.rho_adaptive and self.rho is not None:
            raise ValueError("rho_adaptive chooses ρ itself: leave rho unset (None)")
        return self

    @property
    def miss_model(self) -> Literal["velocity_line", "los_line", "closest_approach"]:
        """The miss-distance model of this learner's reward (and of its metrics)."""
        return self.miss if self.reward == "cooperative" else self.noncoop_miss
