"""The messages of a run: one frozen pydantic model per kind, msgpack on the wire.

Every message is a msgpack map with ``kind`` (a string naming the model) and ``v`` (the
envelope's version, 4). The runtime's own messages (``info``, ``start``, ``end``,
``shutdown``, ``links``) are fixed; the scenario's data travels in the ``obs``, ``state``
and ``action`` messages as :mod:`~comms.payload` maps of named arrays and scalars, tagged
with the scenario's schema name and version (``schema_name``, ``schema_version``), so that the
runtime carries any scenario and any msgpack client can read them. A breaking change of a
model is a new version, never an edit in place.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Annotated, Any, Literal, TypeVar

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, PlainSerializer, TypeAdapter
from pydantic_core import PydanticUndefined

from comms import payload

SCHEMA_VERSION = 4
MAX_AGENTS = 4096

#: A scenario's payload: validated on receipt, arrays as dtype/shape/bytes on the wire.
Data = Annotated[
    payload.Payload, BeforeValidator(payload.from_wire), PlainSerializer(payload.to_wire)
]
AgentId = Annotated[int, Field(ge=0, lt=MAX_AGENTS)]
Tick = Annotated[int, Field(ge=0, le=10_000_000)]
Count = Annotated[int, Field(ge=0)]
SchemaName = Annotated[str, Field(pattern=r"^[A-Za-z0-9_.:-]{1,128}$")]

#: What a decoy counts of one incoming link per episode: the columns of a
#: :class:`LinkReport` row after the sender, and of ``links_*`` in every results table.
LINK_COUNTS: tuple[str, ...] = ("sent", "delivered", "dropped", "duplicated", "delayed")


M = TypeVar("M", bound=BaseModel)


@functools.cache
def field_defaults(model: type[BaseModel]
                   ) -> tuple[dict[str, Any], tuple[tuple[str, Callable[[], Any]], ...]]:
    """``model``'s fields in order with their defaults (a factory's made once, shared: to
    be read, never changed; None for a required field), and the fields whose default a
    factory makes, with it."""
    plain: dict[str, Any] = {}
    made: list[tuple[str, Callable[[], Any]]] = []
    for name, info in model.model_fields.items():
        default = info.get_default(call_default_factory=True)
        plain[name] = None if default is PydanticUndefined else default
        if info.default_factory is not None:
            made.append((name, info.default_factory))  # type: ignore[arg-type]
    return plain, tuple(made)


def construct(model: type[M], **values: Any) -> M:
    """``model.model_construct(**values)`` at a tenth of its cost, for values that are
    trusted (made by the runtime, or checked already): the runtime makes one per peer and
    tick."""
    plain, made = field_defaults(model)
    fields = {**plain, **values}
    for name, factory in made:
        if name not in values:
            fields[name] = factory()
    obj = object.__new__(model)
    object.__setattr__(obj, "__dict__", fields)
    object.__setattr__(obj, "__pydantic_fields_set__", set(values))
    object.__setattr__(obj, "__pydantic_extra__", None)
    object.__setattr__(obj, "__pydantic_private__", None)
    return obj


class _Message(BaseModel):
    # No field takes a NaN or an infinity (a payload's floats are checked by its codec).
    model_config = ConfigDict(frozen=True, extra="forbid", arbitrary_types_allowed=True,
                              allow_inf_nan=False)

    v: Literal[4] = 4


class Tagged(_Message):
    """A message that carries scenario data, tagged with the scenario's schema."""

    schema_name: SchemaName
    schema_version: Annotated[int, Field(ge=0)]
    episode: Annotated[int, Field(ge=0)]
    tick: Tick
    agent: AgentId
    data: Data


class Info(_Message):
    """The run's configuration, published by the world whenever a decoy appears."""

    kind: Literal["info"] = "info"
    run: str
    scenario: str
    schema_name: SchemaName
    schema_version: Annotated[int, Field(ge=0)]
    n_agents: Annotated[int, Field(ge=1, le=MAX_AGENTS)]
    episodes: Annotated[int, Field(ge=1)]
    seed: Annotated[int, Field(ge=0)]
    world: dict[str, Any]
    learner: dict[str, Any]
    realtime: bool = False
    speed: Annotated[float, Field(gt=0.0)] = 1.0
    dt_s: Annotated[float, Field(gt=0.0)] = 0.1
    peer_deadline_s: Annotated[float, Field(gt=0.0)] = 1.0
    network: dict[str, Any] = Field(default_factory=dict)
    rejoin: Literal["checkpoint", "fresh"] = "checkpoint"
    checkpoint_every: Annotated[int, Field(ge=1)] = 10


class Start(_Message):
    """Episode ``episode`` begins; its randomness is spawned from ``seed``."""

    kind: Literal["start"] = "start"
    episode: Annotated[int, Field(ge=0)]
    seed: Annotated[int, Field(ge=0)]


class Observation(Tagged):
    """What agent ``agent`` senses at ``tick`` (only what it senses), from the world."""

    kind: Literal["obs"] = "obs"


class Relayed(BaseModel):
    """Another agent's shared data at ``tick``, as a third agent forwards it (``said_ahead``:
    the data is the forecast that agent said a tick ahead)."""

    model_config = ConfigDict(frozen=True, extra="forbid", arbitrary_types_allowed=True)

    tick: Tick
    agent: AgentId
    data: Data
    said_ahead: bool = False


class Share(Tagged):
    """What agent ``agent`` shares with its peers for ``tick``.

    ``relayed`` holds the freshest shares the sender holds of other agents (multi-hop
    relay; empty unless the run relays); ``said_ahead``: this is the forecast the sender
    said a tick ahead with its action (sent again on request, or handed over in its
    process).
    """

    kind: Literal["state"] = "state"
    relayed: tuple[Relayed, ...] = ()
    said_ahead: bool = False


class Action(Tagged):
    """Agent ``agent``'s action for ``tick`` (``data``) and what it reports of its
    learning (``report``), with what it acted on: how many expected shares were missing,
    ``heard``: each peer's share it used, as ``(peer, tick of that share, whether it was
    the peer's forecast)``, its link events ``(message tick, sender, reason, delay in
    ticks)``, and whether this is the first action of a process that (re)joined the run
    (``joined``), resumed from its checkpoint of ``checkpoint_tick`` (-1: none). With the
    world's record of which actions came in time, that is all a replay needs.

    ``forecast`` (with ``relayed``) is the agent's share for ``tick + 1`` said ahead, for
    its peers, who subscribe to its actions: one message per agent and tick carries both.
    """

    kind: Literal["action"] = "action"
    report: Data = Field(default_factory=dict)
    stale_peers: Count = 0
    heard: tuple[tuple[AgentId, Tick, bool], ...] = ()
    joined: bool = False
    checkpoint_tick: Annotated[int, Field(ge=-1)] = -1
    link_events: tuple[tuple[int, int, str, int], ...] = ()
    forecast: Data | None = None
    relayed: tuple[Relayed, ...] = ()

    def forecast_share(self) -> Share | None:
        """The share for ``tick + 1`` this action carries, if any."""
        if self.forecast is None:
            return None
        return construct(
            Share, schema_name=self.schema_name, schema_version=self.schema_version,
            episode=self.episode, agent=self.agent, tick=self.tick + 1, data=self.forecast,
            relayed=self.relayed, said_ahead=True)


class LinkReport(_Message):
    """Agent ``agent``'s counts of its incoming links for one episode.

    ``rows``: the sender, then :data:`LINK_COUNTS`, per link. The process-wide figures
    (``rejected``, ``published``, ``published_bytes``, ``received``: messages of the
    agents' peers the transport delivered, ``cpu_s``: CPU seconds of the whole process in
    the episode, ``rss_mib``: its resident memory at the episode's end) count since the
    process's previous report and ride on the report of the first agent it hosts; the
    others carry zeros.
    """

    kind: Literal["links"] = "links"
    episode: Annotated[int, Field(ge=0)]
    agent: AgentId
    rows: tuple[tuple[int, Count, Count, Count, Count, Count], ...]
    rejected: dict[str, Count] = Field(default_factory=dict)
    published: Count = 0
    published_bytes: Count = 0
    received: Count = 0
    peak_rss_mib: Annotated[float, Field(ge=0.0)] = 0.0
    rss_mib: Annotated[float, Field(ge=0.0)] = 0.0
    cpu_s: Annotated[float, Field(ge=0.0)] = 0.0


class Progress(_Message):
    """Episode ``episode`` has reached ``tick``: said every few seconds of a long episode."""

    kind: Literal["progress"] = "progress"
    episode: Annotated[int, Field(ge=0)]
    tick: Tick


#: Why a well-formed message is dropped only for its timing (it came too late or too
#: early: in real time, the network's doing, not bad input).
TIMING_REASONS: frozenset[str] = frozenset(("stale", "future_tick", "early"))


class EpisodeEnd(_Message):
    """Episode ``episode`` ended after ``ticks`` ticks (0 … ticks − 1), with its health: the
    actions that missed their tick of the ``actions`` expected, and the largest real-time
    tick jitter."""

    kind: Literal["end"] = "end"
    episode: Annotated[int, Field(ge=0)]
    ticks: Tick
    late_actions: Count = 0
    actions: Count = 0
    max_tick_jitter_ms: float = 0.0


class Resend(_Message):
    """Lock-step: the world has waited ``resend_after_s`` for the actions of ``agents`` at
    ``tick``; each agent sends again what it sent for that tick (its action, if it acted,
    and its share), so that a message lost on the way costs a delay, not a different run.
    """

    kind: Literal["resend"] = "resend"
    episode: Annotated[int, Field(ge=0)]
    tick: Tick
    agents: tuple[AgentId, ...]


class Shutdown(_Message):
    """The run is over (``complete`` false when it was interrupted)."""

    kind: Literal["shutdown"] = "shutdown"
    complete: bool = True
    reason: str = ""


Message = Annotated[
    Info | Start | Observation | Share | Action | EpisodeEnd | Resend | Progress | Shutdown
    | LinkReport,
    Field(discriminator="kind"),
]
MESSAGE_ADAPTER: TypeAdapter[Message] = TypeAdapter(Message)
KINDS: frozenset[str] = frozenset(
    ("info", "start", "obs", "state", "action", "end", "resend", "progress", "shutdown",
     "links")
)
