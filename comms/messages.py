"""The messages of a run: one frozen, typed struct per kind, msgpack on the wire.

Every message is a msgpack map with ``kind`` (a string naming the struct) and ``v`` (the
envelope's version, 5). The runtime's own messages (``info``, ``start``, ``end``,
``shutdown``, ``links``) are fixed; the scenario's data travels in the ``obs``, ``state``
and ``action`` messages as :mod:`~comms.payload` maps of named arrays and scalars, tagged
with the scenario's schema name and version (``schema_name``, ``schema_version``), so that the
runtime carries any scenario and any msgpack client can read them. A breaking change of a
struct is a new version, never an edit in place.

The structs are :mod:`msgspec`'s: :mod:`comms.codec` decodes and checks every field of a
message in one pass in C (types, ranges, no unknown fields, no NaN or infinity), and
making one in process checks nothing (the runtime makes what it sends). A payload's own
fields are checked by :func:`comms.payload.from_wire` as the codec decodes them, and
against the scenario's schema by the receiver.
"""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING, Annotated, Any, ClassVar, Literal

from msgspec import Meta, Struct

from comms.payload import Payload, WirePayload

if TYPE_CHECKING:
    Data = Payload
else:  # what the decoder makes of a payload, and checks, in C (arrays: WireArray)
    Data = WirePayload

SCHEMA_VERSION = 5  # 5: progress carries the world's refusals so far
MAX_AGENTS = 4096

_FLOAT_MAX = sys.float_info.max
AgentId = Annotated[int, Meta(ge=0, lt=MAX_AGENTS)]
Tick = Annotated[int, Meta(ge=0, le=10_000_000)]
Natural = Annotated[int, Meta(ge=0)]
Count = Natural
#: What a schema's name may be.
SCHEMA_NAME = r"^[A-Za-z0-9_.:-]{1,128}$"
SchemaName = Annotated[str, Meta(pattern=SCHEMA_NAME)]
#: The schema name of a message that carries scenario data: its length checked in C, its
#: characters (:data:`SCHEMA_NAME`) by :func:`comms.codec.decode` against the few names it
#: has seen (a regular expression matched in every message cost a third of its decoding).
TaggedSchemaName = Annotated[str, Meta(min_length=1, max_length=128)]
#: A float field of a message: finite (neither NaN nor an infinity), and at least 0.
Amount = Annotated[float, Meta(ge=0.0, le=_FLOAT_MAX)]
Positive = Annotated[float, Meta(gt=0.0, le=_FLOAT_MAX)]

#: The most characters of a refusal's example a progress message carries.
EXAMPLE_CHARS = 400

#: What an agent counts of one incoming link per episode: the columns of a
#: :class:`LinkReport` row after the sender, and of ``links_*`` in every results table.
LINK_COUNTS: tuple[str, ...] = ("sent", "delivered", "dropped", "duplicated", "delayed")


class _Message(Struct, frozen=True, kw_only=True, forbid_unknown_fields=True,
               tag_field="kind"):
    #: The message's kind, as on the wire.
    kind: ClassVar[str]

    v: Literal[5] = 5


class Tagged(_Message, frozen=True, kw_only=True):
    """A message that carries scenario data, tagged with the scenario's schema."""

    schema_name: TaggedSchemaName
    schema_version: Natural
    episode: Natural
    tick: Tick
    agent: AgentId
    data: Data


class Info(_Message, frozen=True, kw_only=True, tag="info"):
    """The run's configuration, published by the world whenever an agent appears
    (``position_field``: the share field that locates an agent, for a range-limited
    topology; empty when the scenario has none)."""

    kind: ClassVar[str] = "info"
    run: str
    scenario: str
    schema_name: SchemaName
    schema_version: Natural
    n_agents: Annotated[int, Meta(ge=1, le=MAX_AGENTS)]
    episodes: Annotated[int, Meta(ge=1)]
    seed: Natural
    world: dict[str, Any]
    learner: dict[str, Any]
    realtime: bool = False
    speed: Positive = 1.0
    dt_s: Positive = 0.1
    peer_deadline_s: Positive = 1.0
    network: dict[str, Any] = {}
    rejoin: Literal["checkpoint", "fresh"] = "checkpoint"
    checkpoint_every: Annotated[int, Meta(ge=1)] = 10
    position_field: Annotated[str, Meta(max_length=64)] = ""


class Start(_Message, frozen=True, kw_only=True, tag="start"):
    """Episode ``episode`` begins; its randomness is spawned from ``seed``."""

    kind: ClassVar[str] = "start"
    episode: Natural
    seed: Natural


class Observation(Tagged, frozen=True, kw_only=True, tag="obs"):
    """What agent ``agent`` senses at ``tick`` (only what it senses), from the world."""

    kind: ClassVar[str] = "obs"


class Relayed(Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """Another agent's shared data at ``tick``, as a third agent forwards it (``said_ahead``:
    the data is the forecast that agent said a tick ahead)."""

    tick: Tick
    agent: AgentId
    data: Data
    said_ahead: bool = False


class Share(Tagged, frozen=True, kw_only=True, tag="state"):
    """What agent ``agent`` shares with its peers for ``tick``.

    ``relayed`` holds the freshest shares the sender holds of other agents (multi-hop
    relay; empty unless the run relays); ``said_ahead``: this is the forecast the sender
    said a tick ahead with its action (sent again on request, or handed over in its
    process).
    """

    kind: ClassVar[str] = "state"
    relayed: tuple[Relayed, ...] = ()
    said_ahead: bool = False


class Action(Tagged, frozen=True, kw_only=True, tag="action"):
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

    kind: ClassVar[str] = "action"
    report: Data = {}
    stale_peers: Count = 0
    heard: tuple[tuple[AgentId, Tick, bool], ...] = ()
    joined: bool = False
    checkpoint_tick: Annotated[int, Meta(ge=-1)] = -1
    link_events: tuple[tuple[int, int, str, int], ...] = ()
    forecast: Data | None = None
    relayed: tuple[Relayed, ...] = ()


class LinkReport(_Message, frozen=True, kw_only=True, tag="links"):
    """Agent ``agent``'s counts of its incoming links for one episode.

    ``rows``: the sender, then :data:`LINK_COUNTS`, per link. The process-wide figures
    (``rejected``, ``published``, ``published_bytes``, ``received``: messages of the
    agents' peers the transport delivered, ``cpu_s``: CPU seconds of the whole process in
    the episode, ``rss_mib``: its resident memory at the episode's end) count since the
    process's previous report and ride on the report of the first agent it hosts; the
    others carry zeros.
    """

    kind: ClassVar[str] = "links"
    episode: Natural
    agent: AgentId
    rows: tuple[tuple[int, Count, Count, Count, Count, Count], ...]
    rejected: dict[str, Count] = {}
    published: Count = 0
    published_bytes: Count = 0
    received: Count = 0
    peak_rss_mib: Amount = 0.0
    rss_mib: Amount = 0.0
    cpu_s: Amount = 0.0


class Progress(_Message, frozen=True, kw_only=True, tag="progress"):
    """Episode ``episode`` has reached ``tick``: said every few seconds of a long episode,
    and soon after the world refuses an action for a reason it had not said yet. With the
    actions the world refused in the run so far, by reason (``rejected``), and an example
    of each reason: the agent, the episode and tick, the field, its value and the rule
    (``rejected_examples``)."""

    kind: ClassVar[str] = "progress"
    episode: Natural
    tick: Tick
    rejected: dict[str, Count] = {}
    rejected_examples: dict[str, Annotated[str, Meta(max_length=EXAMPLE_CHARS)]] = {}


#: Why a well-formed message is dropped only for its timing (it came too late or too
#: early: in real time, the network's doing, not bad input).
TIMING_REASONS: frozenset[str] = frozenset(("stale", "future_tick", "early"))


class EpisodeEnd(_Message, frozen=True, kw_only=True, tag="end"):
    """Episode ``episode`` ended after ``ticks`` ticks (0 … ticks − 1), with its health: the
    actions that missed their tick of the ``actions`` expected, and the largest real-time
    tick jitter."""

    kind: ClassVar[str] = "end"
    episode: Natural
    ticks: Tick
    late_actions: Count = 0
    actions: Count = 0
    max_tick_jitter_ms: Amount = 0.0


class Resend(_Message, frozen=True, kw_only=True, tag="resend"):
    """Lock-step: the world has waited ``resend_after_s`` for the actions of ``agents`` at
    ``tick``; each agent sends again what it sent for that tick (its action, if it acted,
    and its share), so that a message lost on the way costs a delay, not a different run.
    """

    kind: ClassVar[str] = "resend"
    episode: Natural
    tick: Tick
    agents: tuple[AgentId, ...]


class Shutdown(_Message, frozen=True, kw_only=True, tag="shutdown"):
    """The run is over (``complete`` false when it was interrupted)."""

    kind: ClassVar[str] = "shutdown"
    complete: bool = True
    reason: str = ""


#: Every message of a run (the codec decodes to one of them by its ``kind``).
Message = (Info | Start | Observation | Share | Action | EpisodeEnd | Resend | Progress
           | Shutdown | LinkReport)
#: The kinds of message, as on the wire.
KINDS: frozenset[str] = frozenset(m.kind for m in (
    Info, Start, Observation, Share, Action, EpisodeEnd, Resend, Progress, Shutdown,
    LinkReport))
