"""Seeded, message-level impairment of agent-to-agent links: ``UnreliableLinks``.

Every decision about a message on the directed link i → j (lost, delayed, duplicated,
reordered) depends only on the run's seed, the link and the message's sequence number
(its tick), never on wall time, so a faulty lock-step run is exactly reproducible, on one
machine or across several. Impairment acts in decoynet's own comms layer, on the
receiving side, and needs no root.

Loss is Bernoulli (``drop_p``) and/or bursty Gilbert–Elliott, parameterised as Linux
netem's ``gemodel p r 1-h 1-k`` (p: good → bad, r: bad → good, 1-h: loss in the bad
state, 1-k: loss in the good state; fractions, not percent), so that a result can be
cross-checked against ``tc netem``.
"""

from __future__ import annotations

import bisect
import hashlib
import math
import struct
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

Prob = float


class LinkParams(BaseModel):
    """Impairment of one directed link (or of every link, as the default)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    drop_p: float = Field(0.0, ge=0.0, le=1.0, description="independent loss probability")
    gilbert_elliott: tuple[float, float, float, float] | None = Field(
        None, description="bursty loss as netem `gemodel p r 1-h 1-k` (fractions)"
    )
    latency_ticks: int = Field(0, ge=0, le=10_000, description="lock-step delay in ticks")
    jitter_ticks: float = Field(0.0, ge=0.0, le=1000.0, description="lock-step jitter")
    latency_ms: float = Field(0.0, ge=0.0, le=60_000.0, description="real-time delay")
    jitter_ms: float = Field(0.0, ge=0.0, le=60_000.0, description="real-time jitter")
    jitter_dist: Literal["uniform", "normal"] = Field(
        "uniform", description="jitter uniform in ±J, or normal with σ = J (clipped at 4σ)"
    )
    duplicate_p: float = Field(0.0, ge=0.0, le=1.0, description="a second copy, a tick later")
    reorder_p: float = Field(
        0.0, ge=0.0, le=1.0, description="held back one tick, so the next message overtakes"
    )

    @field_validator("gilbert_elliott")
    @classmethod
    def _ge(cls, v: tuple[float, float, float, float] | None) -> Any:
        if v is not None and not all(0.0 <= x <= 1.0 for x in v):
            raise ValueError(f"gilbert_elliott p, r, 1-h, 1-k must be in [0, 1], got {v}")
        return v

    @property
    def max_delay_ticks(self) -> int:
        """The longest delay this link can give a message, in ticks."""
        span = self.jitter_ticks * (4.0 if self.jitter_dist == "normal" else 1.0)
        extra = int(self.reorder_p > 0) + int(self.duplicate_p > 0)
        return self.latency_ticks + math.ceil(span) + extra


class LinkOverride(BaseModel):
    """Settings for the links ``src → dst`` (``None``: every agent on that side)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    src: int | None = Field(None, ge=0)
    dst: int | None = Field(None, ge=0)
    params: dict[str, Any] = Field(default_factory=dict)


EventKind = Literal[
    "link_down", "link_up", "agent_down", "agent_up", "partition", "heal", "set"
]


class LinkEventSpec(BaseModel):
    """One scheduled change of the network, at a tick or a simulated second."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    kind: EventKind
    at_tick: int | None = Field(None, ge=0)
    at_s: float | None = Field(None, ge=0.0)
    src: int | None = Field(None, ge=0, description="link_*: sender (None: any)")
    dst: int | None = Field(None, ge=0, description="link_*: receiver (None: any)")
    agent: int | None = Field(None, ge=0, description="agent_*: the agent")
    groups: dict[str, list[int]] = Field(
        default_factory=dict, description="partition: named groups of agents"
    )
    params: dict[str, Any] = Field(default_factory=dict, description="set: new link settings")

    @model_validator(mode="after")
    def _check(self) -> LinkEventSpec:
        if (self.at_tick is None) == (self.at_s is None):
            raise ValueError(f"event {self.kind!r} needs exactly one of at_tick or at_s")
        if self.kind.startswith("agent") and self.agent is None:
            raise ValueError(f"event {self.kind!r} needs `agent`")
        if self.kind == "partition" and not self.groups:
            raise ValueError("event 'partition' needs `groups`, e.g. {a = [0, 1], b = [2, 3]}")
        if self.kind == "set":
            LinkParams.model_validate(self.params)
        return self

    def tick(self, dt_s: float) -> int:
        """When the event takes effect, in ticks."""
        return self.at_tick if self.at_tick is not None else round((self.at_s or 0.0) / dt_s)


class FaultParams(BaseModel):
    """Every link's impairment and the schedule of network events."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    default: LinkParams = Field(default_factory=LinkParams)
    links: tuple[LinkOverride, ...] = Field(
        (), description="per-link settings: [[network.faults.links]] src, dst, params")
    schedule: tuple[LinkEventSpec, ...] = Field(
        (), description="timed events: [[network.faults.schedule]] kind (link_down, "
        "agent_down, partition, set, ...), at_tick or at_s")

    @model_validator(mode="after")
    def _check(self) -> FaultParams:
        for o in self.links:
            LinkParams.model_validate({**self.default.model_dump(), **o.params})
        return self


@dataclass(frozen=True, slots=True)
class Verdict:
    """What happens to one message on one link."""

    deliver: bool
    reason: str
    delay_ticks: int = 0
    delay_ms: float = 0.0
    duplicate: bool = False
    reordered: bool = False


_PERFECT = LinkParams()
_DELIVERED = Verdict(True, "delivered")
_NO_LINK = Verdict(False, "no_link")


def uniform(seed: int, src: int, dst: int, seq: int, purpose: int) -> float:
    """A uniform in [0, 1) that depends only on its arguments (counter-based)."""
    digest = hashlib.blake2b(struct.pack("<qiiqi", seed, src, dst, seq, purpose),
                             digest_size=8).digest()
    return int.from_bytes(digest, "little") / 2.0**64


_LOSS, _GE_STEP, _GE_LOSS, _JITTER, _DUP, _REORDER, _JITTER2 = range(7)


class UnreliableLinks:
    """Decides the fate of every message on every directed link, reproducibly.

    Args:
        faults: impairment settings and schedule.
        adjacency: ``adj[i, j]``: whether the link i → j exists.
        link_settings: per-link settings from an edge list, over the defaults.
        seed: the run's link seed.
        dt_s: the tick length (for events given in seconds).
    """

    def __init__(self, faults: FaultParams, adjacency: NDArray[np.bool_],
                 link_settings: dict[tuple[int, int], dict[str, Any]] | None, seed: int,
                 dt_s: float) -> None:
        self.faults = faults
        self.adj = adjacency
        self.n = int(adjacency.shape[0])
        self.seed = seed
        self._base: dict[tuple[int, int], LinkParams] = {}
        for (i, j), extra in (link_settings or {}).items():
            self._base[(i, j)] = self.faults.default.model_copy(update=_link_fields(extra))
        for o in faults.links:
            for i in range(self.n) if o.src is None else [o.src]:
                for j in range(self.n) if o.dst is None else [o.dst]:
                    base = self._base.get((i, j), faults.default)
                    self._base[(i, j)] = LinkParams.model_validate(
                        {**base.model_dump(), **o.params})
        self._events = sorted(faults.schedule, key=lambda e: e.tick(dt_s))
        self._event_ticks = [e.tick(dt_s) for e in self._events]
        # Link → the Gilbert–Elliott state each message found, by sequence number.
        self._ge: dict[tuple[int, int], bytearray] = {}
        # Every verdict is a pure function of (link, seq): each is worked out once.
        self._verdicts: dict[tuple[int, int, int], Verdict] = {}
        self._forgotten = -1  # the verdicts before this tick are dropped
        # (link, events passed) → the link's settings: they change only at events.
        self._settings: dict[tuple[int, int, int], tuple[LinkParams, str | None]] = {}
        ps = [faults.default, *self._base.values()]
        ps += [LinkParams.model_validate({**faults.default.model_dump(), **e.params})
               for e in self._events if e.kind == "set"]
        self._max_delay = max(p.max_delay_ticks for p in ps)
        # No fault anywhere, ever: every message on a link is delivered as sent.
        self._perfect = not self._events and all(p == _PERFECT for p in ps)
        self._linked: list[list[bool]] = (adjacency.astype(bool).tolist() if self._perfect
                                          else [])  # read only where perfect

    def params(self, src: int, dst: int, tick: int) -> tuple[LinkParams, str | None]:
        """The link's settings at ``tick``, and why it is down (None when up)."""
        key = (src, dst, bisect.bisect_right(self._event_ticks, tick))
        found = self._settings.get(key)
        if found is None:
            found = self._settings[key] = self._scan_schedule(src, dst, tick)
        return found

    def _scan_schedule(self, src: int, dst: int, tick: int) -> tuple[LinkParams, str | None]:
        p = self._base.get((src, dst), self.faults.default)
        down: str | None = None
        groups: dict[str, list[int]] = {}
        agents_down: set[int] = set()
        links_down: set[tuple[int | None, int | None]] = set()
        for e, at in zip(self._events, self._event_ticks, strict=True):
            if at > tick:
                break
            if e.kind == "link_down":
                links_down.add((e.src, e.dst))
            elif e.kind == "link_up":
                links_down.discard((e.src, e.dst))
            elif e.kind == "agent_down":
                agents_down.add(e.agent or 0)
            elif e.kind == "agent_up":
                agents_down.discard(e.agent or 0)
            elif e.kind == "partition":
                groups = e.groups
            elif e.kind == "heal":
                groups = {}
            elif e.kind == "set" and _matches(e, src, dst):
                p = LinkParams.model_validate({**p.model_dump(), **e.params})
        if src in agents_down or dst in agents_down:
            down = "agent_down"
        elif any(_link_in(ld, src, dst) for ld in links_down):
            down = "link_down"
        elif groups and _group_of(groups, src) != _group_of(groups, dst):
            down = "partitioned"
        return p, down

    def decide(self, src: int, dst: int, seq: int) -> Verdict:
        """The fate of message ``seq`` (its tick) on the link ``src → dst``."""
        if self._perfect:
            return _DELIVERED if self._linked[src][dst] else _NO_LINK
        key = (src, dst, seq)
        verdict = self._verdicts.get(key)
        if verdict is None:
            verdict = self._verdicts[key] = self._decide(src, dst, seq)
        return verdict

    def forget(self, before: int) -> None:
        """Drop the verdicts of messages older than ``before`` (they are not asked again;
        the links of several agents may be shared, each forgetting)."""
        if before > self._forgotten:
            self._forgotten = before
            self._verdicts = {k: v for k, v in self._verdicts.items() if k[2] >= before}

    def _decide(self, src: int, dst: int, seq: int) -> Verdict:
        if not self.adj[src, dst]:
            return _NO_LINK
        p, down = self.params(src, dst, seq)
        lost_ge = self._gilbert_elliott(src, dst, seq, p)
        if down is not None:
            return Verdict(False, down)
        if lost_ge:
            return Verdict(False, "dropped_burst")

        def u(purpose: int) -> float:
            return uniform(self.seed, src, dst, seq, purpose)

        if p.drop_p > 0.0 and u(_LOSS) < p.drop_p:
            return Verdict(False, "dropped")
        # The jitter's draws only where a link has jitter (without, it is 0 whatever they are).
        u1, u2 = (u(_JITTER), u(_JITTER2)) if p.jitter_ticks > 0 or p.jitter_ms > 0 else (0.0, 0.0)
        delay = p.latency_ticks + _jitter(p.jitter_ticks, p.jitter_dist, u1, u2, integer=True)
        delay_ms = p.latency_ms + _jitter(p.jitter_ms, p.jitter_dist, u1, u2, integer=False)
        reordered = p.reorder_p > 0.0 and u(_REORDER) < p.reorder_p
        duplicate = p.duplicate_p > 0.0 and u(_DUP) < p.duplicate_p
        return Verdict(True, "delivered", int(max(0, delay)) + int(reordered),
                       max(0.0, delay_ms), duplicate, reordered)

    def _gilbert_elliott(self, src: int, dst: int, seq: int, p: LinkParams) -> bool:
        """Whether message ``seq`` is lost by the link's two-state chain.

        As netem: the loss of a message is decided by the state it found, then the state
        moves on, by the link's settings at that message's tick. The states found are
        kept, so the chain advances once over an episode, in whatever order it is asked.
        """
        if p.gilbert_elliott is None:
            return False
        _, _, bad_loss, good_loss = p.gilbert_elliott
        found = self._ge.setdefault((src, dst), bytearray(1))  # message 0 finds it good
        while len(found) <= seq:
            s = len(found) - 1
            found.append(self._step(found[s], s, src, dst))
        return uniform(self.seed, src, dst, seq, _GE_LOSS) < (bad_loss if found[seq] else good_loss)

    def _step(self, state: int, seq: int, src: int, dst: int) -> int:
        """The chain's state after message ``seq`` (in ``state``) passed."""
        ge = self.params(src, dst, seq)[0].gilbert_elliott
        if ge is None:  # the chain is off at this tick: it rests in the good state
            return 0
        pg, r = ge[0], ge[1]
        u = uniform(self.seed, src, dst, seq, _GE_STEP)
        if state == 0:
            return 1 if u < pg else 0
        return 0 if u < r else 1

    def max_delay_ticks(self) -> int:
        """The longest delay any link can give, in ticks (a bound for waiting)."""
        return self._max_delay

    @property
    def perfect(self) -> bool:
        """No fault anywhere, ever: every message on a link is delivered as sent (only the
        topology decides who hears whom)."""
        return self._perfect


def _jitter(j: float, dist: str, u1: float, u2: float, integer: bool) -> float:
    if j <= 0.0:
        return 0
    if dist == "uniform":
        x = (2.0 * u1 - 1.0) * j
    else:  # Box–Muller, clipped at 4σ
        z = math.sqrt(-2.0 * math.log(max(u1, 1e-300))) * math.cos(2.0 * math.pi * u2)
        x = max(-4.0, min(4.0, z)) * j
    return round(x) if integer else x


def _matches(e: LinkEventSpec, src: int, dst: int) -> bool:
    return (e.src is None or e.src == src) and (e.dst is None or e.dst == dst)


def _link_in(spec: tuple[int | None, int | None], src: int, dst: int) -> bool:
    return (spec[0] is None or spec[0] == src) and (spec[1] is None or spec[1] == dst)


def _group_of(groups: dict[str, list[int]], agent: int) -> str:
    for name, members in groups.items():
        if agent in members:
            return name
    return ""


def _link_fields(extra: dict[str, Any]) -> dict[str, Any]:
    fields = LinkParams.model_fields
    bad = sorted(set(extra) - set(fields))
    if bad:
        raise ValueError(f"unknown link settings {bad}; known: {sorted(fields)}")
    return {k: (int(v) if fields[k].annotation is int else v) for k, v in extra.items()}
