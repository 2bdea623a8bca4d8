"""Runtime parameters of a networked run: lock-step or real time, and its deadlines."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class RuntimeParams(BaseModel):
    """How the world and the decoys pace a networked run.

    In lock-step mode (the default) the world publishes tick t, waits for every decoy's
    action for tick t up to ``action_deadline_s``, then steps; a decoy waits for the other
    decoys' states for tick t up to ``peer_deadline_s``. In real-time mode the world ticks
    every ``Δt / speed`` seconds of wall clock whatever the decoys do.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    realtime: bool = Field(False, description="tick on the wall clock instead of lock-step")
    speed: float = Field(1.0, gt=0.0, le=1000.0, description="real-time speed-up factor")
    action_deadline_s: float = Field(
        1.0, gt=0.0, le=3600.0, description="lock-step: how long the world waits for actions"
    )
    peer_deadline_s: float = Field(
        1.0, gt=0.0, le=3600.0, description="how long a decoy waits for the others' states"
    )
    leave_timeout_s: float = Field(
        5.0, gt=0.0, description="how long the world waits for the decoys to leave at the end"
    )
    ready_timeout_s: float = Field(
        60.0, gt=0.0, description="how long the world waits for every decoy to be ready"
    )
