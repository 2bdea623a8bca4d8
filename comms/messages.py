"""The messages of a run: one frozen pydantic model per kind, msgpack on the wire.

Every message is a msgpack map with ``kind`` (a string naming the model) and ``v`` (the
schema version, 1). Vectors travel as maps ``{"dtype": "<f8", "shape": [2], "data":
<16 raw bytes>}``, little-endian float64, so any msgpack library in any language decodes
them. A breaking change of a model is a new version, never an edit in place.
"""

from __future__ import annotations

import math
import struct
from typing import Annotated, Any, Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, PlainSerializer, TypeAdapter

SCHEMA_VERSION = 1
MAX_AGENTS = 4096


_VEC2 = struct.Struct("<2d")


def _to_vec2(value: Any) -> NDArray[np.float64]:
    if isinstance(value, dict):  # the wire form, first: it is the hot path
        if value.keys() != {"dtype", "shape", "data"}:
            raise ValueError("an array is a map of exactly dtype, shape and data")
        if value["dtype"] != "<f8" or value["shape"] != [2]:
            raise ValueError(f"expected a <f8 array of shape [2], got {value['dtype']!r} "
                             f"{value['shape']!r}")
        data = value["data"]
        if not isinstance(data, bytes) or len(data) != _VEC2.size:
            raise ValueError("array data must be 16 raw bytes")
        x, y = _VEC2.unpack(data)
    elif isinstance(value, np.ndarray | list | tuple):
        arr = np.asarray(value, dtype=np.float64)
        if arr.shape != (2,):
            raise ValueError(f"expected shape (2,), got {arr.shape}")
        x, y = float(arr[0]), float(arr[1])
    else:
        raise ValueError(f"not an array: {type(value).__name__}")
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError("array holds NaN or infinity")
    out = np.array((x, y))
    out.setflags(write=False)
    return out


def _from_vec2(arr: NDArray[np.float64]) -> dict[str, Any]:
    return {"dtype": "<f8", "shape": [2], "data": _VEC2.pack(float(arr[0]), float(arr[1]))}


#: A finite 2-vector (a position), float64 on the wire as dtype/shape/bytes.
Vec2 = Annotated[
    NDArray[np.float64], BeforeValidator(_to_vec2), PlainSerializer(_from_vec2)
]
Finite = Annotated[float, Field(allow_inf_nan=False)]
AgentId = Annotated[int, Field(ge=0, lt=MAX_AGENTS)]
Tick = Annotated[int, Field(ge=0, le=10_000_000)]


class _Message(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", arbitrary_types_allowed=True)

    v: Literal[1] = 1


class Info(_Message):
    """The run's configuration, published by the world whenever a decoy appears."""

    kind: Literal["info"] = "info"
    run: str
    n_agents: Annotated[int, Field(ge=1, le=MAX_AGENTS)]
    episodes: Annotated[int, Field(ge=1)]
    seed: Annotated[int, Field(ge=0)]
    world: dict[str, Any]
    learner: dict[str, Any]
    realtime: bool = False
    speed: Annotated[float, Field(gt=0.0)] = 1.0
    peer_deadline_s: Annotated[float, Field(gt=0.0)] = 1.0
    network: dict[str, Any] = Field(default_factory=dict)
    rejoin: Literal["checkpoint", "fresh"] = "checkpoint"
    checkpoint_every: Annotated[int, Field(ge=1)] = 10


class Start(_Message):
    """Episode ``episode`` begins; its randomness is spawned from ``seed``."""

    kind: Literal["start"] = "start"
    episode: Annotated[int, Field(ge=0)]
    seed: Annotated[int, Field(ge=0)]


class _DecoyFields(_Message):
    """What a decoy shares of itself: its FT and its attacker at ``tick``."""

    tick: Tick
    agent: AgentId
    ft: Vec2
    heading: Annotated[int, Field(ge=0)]
    attacker: Vec2
    gamma: Finite
    los: Finite


class Observation(_DecoyFields):
    """What decoy ``agent`` senses at ``tick``: the HVA, the honeypot, its FT, its attacker."""

    kind: Literal["obs"] = "obs"
    episode: Annotated[int, Field(ge=0)]
    ship: Vec2
    honeypot: Vec2


class PeerState(_DecoyFields):
    """A decoy's state at ``tick`` as another decoy relays it."""

    kind: Literal["peer"] = "peer"


class AgentState(_DecoyFields):
    """Decoy ``agent``'s own state at ``tick``, shared with the other decoys.

    ``relayed`` holds the freshest states the sender knows of other decoys (multi-hop
    relay; empty unless the run relays).
    """

    kind: Literal["state"] = "state"
    episode: Annotated[int, Field(ge=0)]
    relayed: tuple[PeerState, ...] = ()


class Action(_Message):
    """Decoy ``agent``'s heading for ``tick``, with what it learned from the last step."""

    kind: Literal["action"] = "action"
    episode: Annotated[int, Field(ge=0)]
    tick: Tick
    agent: AgentId
    heading: Annotated[int, Field(ge=0)]
    reward: float | None = None
    max_regret: float | None = None
    fallback: bool = False
    stale_peers: Annotated[int, Field(ge=0)] = 0
    ages: tuple[int, ...] = ()
    link_events: tuple[tuple[int, int, str, int], ...] = ()


class LinkReport(_Message):
    """Decoy ``agent``'s counts of its incoming links for one episode.

    ``rows``: ``(src, sent, delivered, dropped, duplicated, delayed)`` per link. The
    process-wide figures (``rejected``, ``published``, ``published_bytes``, ``cpu_s``: CPU
    seconds of the whole process in the episode) count since the process's previous report
    and ride on the report of the first decoy it hosts; the others carry zeros.
    """

    kind: Literal["links"] = "links"
    episode: Annotated[int, Field(ge=0)]
    agent: AgentId
    rows: tuple[tuple[int, int, int, int, int, int], ...]
    rejected: dict[str, Annotated[int, Field(ge=0)]] = Field(default_factory=dict)
    published: Annotated[int, Field(ge=0)] = 0
    published_bytes: Annotated[int, Field(ge=0)] = 0
    peak_rss_mib: Annotated[float, Field(ge=0.0)] = 0.0
    cpu_s: Annotated[float, Field(ge=0.0)] = 0.0


class EpisodeEnd(_Message):
    """Episode ``episode`` ended after ``ticks`` ticks."""

    kind: Literal["end"] = "end"
    episode: Annotated[int, Field(ge=0)]
    ticks: Tick


class Shutdown(_Message):
    """The run is over (``complete`` false when it was interrupted)."""

    kind: Literal["shutdown"] = "shutdown"
    complete: bool = True
    reason: str = ""


Message = Annotated[
    Info | Start | Observation | AgentState | Action | EpisodeEnd | Shutdown | LinkReport,
    Field(discriminator="kind"),
]
MESSAGE_ADAPTER: TypeAdapter[Message] = TypeAdapter(Message)
KINDS: frozenset[str] = frozenset(
    ("info", "start", "obs", "state", "action", "end", "shutdown", "links")
)
