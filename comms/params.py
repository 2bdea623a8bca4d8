"""Runtime parameters of a networked run: lock-step or real time, and its deadlines."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from comms.codec import MAX_PAYLOAD_BYTES
from comms.links import FaultParams
from comms.session import MessageLimit
from comms.topology import TopologyParams


class RuntimeParams(BaseModel):
    """How the world and the agents pace a networked run.

    In lock-step mode (the default) the world publishes tick t, waits for every agent's
    action for tick t up to ``action_deadline_s``, then steps; an agent waits for the other
    agents' states for tick t up to ``peer_deadline_s``; every ``resend_after_s`` of that
    wait the world republishes the observations of the agents it waits for and asks every
    agent to send again what it sent for tick t (a lost message is recovered, and counted).
    In real-time mode the world ticks every ``Δt / speed`` seconds of wall clock whatever
    the agents do.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    realtime: bool = Field(False, description="tick on the wall clock instead of lock-step")
    speed: float = Field(1.0, gt=0.0, le=1000.0, description="real-time speed-up factor")
    action_deadline_s: float = Field(
        1.0, gt=0.0, le=3600.0, description="lock-step: how long the world waits for actions"
    )
    peer_deadline_s: float = Field(
        1.0, gt=0.0, le=3600.0, description="how long an agent waits for the others' states"
    )
    leave_timeout_s: float = Field(
        5.0, gt=0.0, description="how long the world waits for the agents to leave at the end"
    )
    rejoin: Literal["checkpoint", "fresh"] = Field(
        "checkpoint", description="a restarted agent resumes its saved regrets, or starts anew"
    )
    checkpoint_every: int = Field(10, ge=1, description="ticks between an agent's checkpoints")
    resend_after_s: float = Field(
        0.25, gt=0.0, le=3600.0, description="lock-step: how long the world waits for an "
        "action before it asks the agents to send again what a lost message carried")
    ready_timeout_s: float = Field(
        60.0, gt=0.0, description="how long the world waits for every agent to be ready"
    )
    agent_errors: Literal["stop", "continue"] = Field(
        "stop", description="an agent process that dies of an error in the scenario's code "
        "stops the run (stop), or the run goes on without that agent (continue: counted as "
        "its outage)")
    rejoin_timeout_s: float = Field(
        30.0, gt=0.0, description="when every agent has left, how long the world waits "
        "for one to come back (the episode paused) before it stops the run")
    max_message_bytes: MessageLimit = Field(
        MAX_PAYLOAD_BYTES, description="the world's session, the run's router, drops any "
        "larger message before it reaches Python or anyone else")


class NetworkParams(BaseModel):
    """The agent-to-agent network: its topology, its faults, and whether agents relay."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    topology: TopologyParams = Field(default_factory=TopologyParams)
    faults: FaultParams = Field(default_factory=FaultParams)
    relay: bool = Field(False, description="agents forward the freshest shares they hold")

    @property
    def ideal(self) -> bool:
        """The paper's network: complete, instant, lossless."""
        return self.topology.name == "complete" and self.faults == FaultParams()
