"""Any scenario played in this process: ``decoynet replay`` recomputes a recorded run bit
for bit, and :func:`play_lockstep` runs one in lock-step on the paper's network.

A run's world records, beside its trace, every action it received (``decisions.csv``, in
time or late): which share of each peer the agent acted on (the peer, the tick of that
share, whether it was the peer's forecast), whether the agent's process had just (re)joined
the run and from which checkpoint it resumed. That is everything a run's outcome depends
on beyond its seed and configuration: what a real network did to the messages (lost,
delayed, late) is in it. The replay plays the run again in this process (the same world and
agents, with the payloads passed through the same wire format) and checks that its trace
equals the recorded ``trace.csv`` line for line, and its metrics ``metrics.json``. The
first tick where they part (a tampered record, one cut short) is named.
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import msgpack

from agents.checkpoints import read_checkpoint, write_checkpoint
from agents.protocol import Agent, Heard
from agents.seeding import run_seeds
from comms.messages import Action, Info
from comms.payload import Payload, Schema, from_wire, to_wire
from experiments.config import ExperimentConfig, load_config
from experiments.errors import ExperimentError
from experiments.processes import make_agent, run_info
from experiments.records import write_json
from world.protocol import World
from world.recorder import (
    DECISION_HEAD,
    TraceWriter,
    decision_columns,
    output_cells,
    output_columns,
    snapshot,
)


class ReplayError(ExperimentError):
    """A run directory that cannot be replayed, or whose replay differs from its record."""


def stop(episode: int, tick: int, why: str) -> ReplayError:
    """The error of a record that stops making sense at ``tick``."""
    return ReplayError(f"the record stops making sense at episode {episode} tick {tick}: "
                       f"{why}")


@dataclass(frozen=True, slots=True)
class Decided:
    """One row of ``decisions.csv``: what one agent acted on at one tick."""

    on_time: bool
    joined: bool
    checkpoint_tick: int
    stale_peers: int
    outputs: tuple[str, ...] | None  # its action and report, as text (None: unchecked)
    heard: tuple[tuple[int, int, bool], ...]


@dataclass
class Recorded:
    """What a run directory holds for a replay."""

    cfg: ExperimentConfig
    run_id: str
    ticks: list[int]  # ticks played per episode
    decided: dict[int, dict[tuple[int, int], Decided]]  # episode → (tick, agent) → row


def read_run(run_dir: Path) -> Recorded:
    """The configuration, run id, episodes and decisions of a recorded run."""
    for name in ("config.toml", "run.json", "world.json", "decisions.csv", "trace.csv"):
        if not (run_dir / name).exists():
            raise ReplayError(f"{run_dir}: no {name} there (a run directory of decoynet run "
                              f"or decoynet world holds it)")
    cfg = load_config(run_dir / "config.toml")
    run_id = str(_json(run_dir / "run.json")["run_id"])
    ticks = [int(e["ticks"]) for e in _json(run_dir / "world.json").get("episodes", [])]
    schema = cfg.plugin.world(cfg.world).schema
    decided = read_decisions(run_dir / "decisions.csv", schema, cfg.n_agents)
    return Recorded(cfg, run_id, ticks, decided)


def _json(path: Path) -> dict[str, Any]:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ReplayError(f"{path}: not readable JSON: {exc}") from exc
    if not isinstance(doc, dict):
        raise ReplayError(f"{path}: not a JSON object")
    return doc


def read_decisions(path: Path, schema: Schema, n: int
                   ) -> dict[int, dict[tuple[int, int], Decided]]:
    """``decisions.csv`` by episode, then (tick, agent); a malformed or repeated row is
    refused, naming its line."""
    columns = decision_columns(schema, n)
    m = len(output_columns(schema))
    out: dict[int, dict[tuple[int, int], Decided]] = {}
    with path.open(encoding="utf-8", newline="") as fh:
        lines = csv.reader(fh)
        if next(lines, None) != list(columns):
            raise ReplayError(f"{path}: its header is not that of this scenario with {n} "
                              f"agents")
        for line, row in enumerate(lines, start=2):
            if len(row) != len(columns):
                raise ReplayError(f"{path}:{line}: {len(row)} fields, not {len(columns)} "
                                  f"(cut short?)")
            (episode, tick, agent), decided = _decided(row, n, m, f"{path}:{line}")
            rows = out.setdefault(episode, {})
            if (tick, agent) in rows:
                raise ReplayError(f"{path}:{line}: a second row for episode {episode} tick "
                                  f"{tick} agent {agent}")
            rows[(tick, agent)] = decided
    return out


def _decided(row: list[str], n: int, m: int, where: str
             ) -> tuple[tuple[int, int, int], Decided]:
    """One row of ``decisions.csv`` with ``n`` agents and ``m`` output columns."""
    k = len(DECISION_HEAD)
    heard_at, ahead_at = k + m, k + m + n
    try:
        episode, tick, agent, on_time, joined, checkpoint, stale = map(int, row[:k])
        heard = tuple((j, int(row[heard_at + j]), row[ahead_at + j] == "1")
                      for j in range(n) if j != agent and int(row[heard_at + j]) >= 0)
    except ValueError as exc:
        raise ReplayError(f"{where}: {exc}") from exc
    if not (0 <= agent < n and min(episode, tick, stale) >= 0 and checkpoint >= -1):
        raise ReplayError(f"{where}: episode, tick, agent or checkpoint_tick out of range")
    if {on_time, joined} - {0, 1}:
        raise ReplayError(f"{where}: on_time and joined are 0 or 1")
    return (episode, tick, agent), Decided(bool(on_time), bool(joined), checkpoint, stale,
                                           tuple(row[k:heard_at]), heard)


def wired(payload: Payload) -> Payload:
    """``payload`` as a receiver gets it over the network (msgpack and back)."""
    packed = msgpack.packb(to_wire(payload), use_bin_type=True)
    return from_wire(msgpack.unpackb(packed, raw=False))


@dataclass
class _Member:
    """One agent of the replay, and the episode it is in."""

    agent: Agent
    episode: int = -1


@dataclass
class _Episode:
    """What one episode of the replay has made so far."""

    index: int
    decided: dict[tuple[int, int], Decided]  # (tick, agent) → what it acted on
    shares: dict[tuple[int, int], Payload] = field(default_factory=dict)  # (agent, tick)
    forecasts: dict[tuple[int, int], Payload] = field(default_factory=dict)
    saved: dict[tuple[int, int], Payload] = field(default_factory=dict)
    needed: set[tuple[int, int]] = field(default_factory=set)  # shares acted on
    checkpoints: set[tuple[int, int]] = field(default_factory=set)  # resumed from


class Replay:
    """Plays a run in this process, writing its trace to ``trace_path``: as ``decided``
    records it (episode → (tick, agent) → what the agent acted on), or, with ``decided``
    None, in lock-step on the paper's network (every agent acts at every tick on every
    peer's share of that tick)."""

    def __init__(self, cfg: ExperimentConfig, run_id: str, trace_path: Path,
                 decided: dict[int, dict[tuple[int, int], Decided]] | None) -> None:
        self.world: World = cfg.plugin.world(cfg.world)
        self.n = self.world.n_agents
        self.info: Info = run_info(cfg, run_id, self.world)
        self.decided = decided
        self.trace = TraceWriter(trace_path, self.world.schema, self.n, self.world.dt_s,
                                 ages=not cfg.network.ideal)
        self.members: dict[int, _Member] = {}
        self.actions = self.on_time = 0

    def run(self, ticks: list[int | None]) -> None:
        """Episode ``e`` for ``ticks[e]`` ticks (None: until the world says it is done)."""
        try:
            for e, played in enumerate(ticks):
                self._episode(e, played)
            extra = sorted((e, t) for e, rows in (self.decided or {}).items() for t, _ in rows
                           if e >= len(ticks) or t >= (ticks[e] or 0))
            if extra:
                raise stop(*extra[0], "an action for a tick the world never played")
        finally:
            self.trace.close()

    def _episode(self, e: int, ticks: int | None) -> None:
        decided = {} if self.decided is None else self.decided.get(e, {})
        ep = _Episode(e, decided)
        for d in decided.values():
            ep.needed |= {(p, t) for p, t, ahead in d.heard if not ahead}
        ep.checkpoints = {(i, d.checkpoint_tick) for (_, i), d in decided.items()
                          if d.checkpoint_tick >= 0}
        self.world.reset(self.info.seed + e)
        for tick in range(ticks) if ticks is not None else itertools.count():
            if self._tick(ep, tick):
                break

    def _rows(self, ep: _Episode, tick: int) -> dict[int, Decided]:
        """What each agent that acted at ``tick`` acted on."""
        if self.decided is None:
            return {i: Decided(True, False, -1, 0, None, tuple(
                (j, tick, False) for j in range(self.n) if j != i)) for i in range(self.n)}
        return {i: d for i in range(self.n) if (d := ep.decided.get((tick, i))) is not None}

    def _tick(self, ep: _Episode, tick: int) -> bool:
        """Play one tick as the world did; whether the episode ended at it."""
        obs = [wired(self.world.observe(i)) for i in range(self.n)]
        rows = self._rows(ep, tick)
        for i, d in rows.items():
            self._begin(ep, tick, i, d)
        for p in range(self.n):
            if p in rows or (p, tick) in ep.needed:
                ep.shares[(p, tick)] = wired(self._member(ep, tick, p).agent.share(
                    tick, obs[p]))
        acts: list[Action | None] = [None] * self.n
        for i, d in rows.items():
            acts[i] = self._act(ep, tick, i, d, obs[i])
        self.actions += len(rows)
        self.on_time += sum(a is not None for a in acts)
        self.trace.write_tick(ep.index, tick, snapshot(self.world.record()), acts,
                              [a is None for a in acts])
        if self.world.done():
            return True
        self.world.step([a.data if a is not None else None for a in acts])
        return False

    def _member(self, ep: _Episode, tick: int, p: int) -> _Member:
        m = self.members.get(p)
        if m is None or m.episode != ep.index:
            raise stop(ep.index, tick, f"a share of agent {p} was acted on, but agent {p} "
                       f"was not in the episode then")
        return m

    def _begin(self, ep: _Episode, tick: int, i: int, d: Decided) -> None:
        """Agent i's process (re)joined, or it begins the episode: as the process did."""
        m = self.members.get(i)
        if m is None or d.joined:
            m = self.members[i] = _Member(make_agent(self.info, i))
        if m.episode == ep.index:
            if d.checkpoint_tick >= 0:
                raise stop(ep.index, tick, f"agent {i} resumed from a checkpoint without "
                           f"(re)joining")
            return
        m.agent.start(run_seeds(self.info.seed + ep.index, self.n).agents[i])
        m.episode = ep.index
        if d.checkpoint_tick >= 0:
            saved = ep.saved.get((i, d.checkpoint_tick))
            if tick == 0 or saved is None:
                raise stop(ep.index, tick, f"agent {i} resumed from its checkpoint of tick "
                           f"{d.checkpoint_tick}, which it never saved")
            m.agent.load(saved)

    def _act(self, ep: _Episode, tick: int, i: int, d: Decided, obs: Payload) -> Action | None:
        peers = {p: Heard(self._heard(ep, tick, i, p, t, ahead), t, tick - t)
                 for p, t, ahead in d.heard}
        decision = self.members[i].agent.act(tick, obs, peers)
        if decision.forecast is not None:
            ep.forecasts[(i, tick + 1)] = wired(decision.forecast)
        if (i, tick) in ep.checkpoints:
            ep.saved[(i, tick)] = _through_a_checkpoint(self.members[i].agent.save())
        schema = self.world.schema
        action = Action(
            schema_name=schema.name, schema_version=schema.version, episode=ep.index,
            tick=tick, agent=i, data=wired(decision.action), report=wired(decision.report),
            stale_peers=d.stale_peers, heard=d.heard, link_events=())
        cells = output_cells(schema, action)
        for col, ours, theirs in zip(output_columns(schema), cells, d.outputs or cells,
                                     strict=True):
            if ours != theirs:
                raise stop(ep.index, tick, f"agent {i}'s {col} replays as {ours!r}, recorded "
                           f"{theirs!r} (in decisions.csv)")
        return action if d.on_time else None

    def _heard(self, ep: _Episode, tick: int, i: int, p: int, t: int, ahead: bool) -> Payload:
        """The share of agent p for tick t that agent i acted on at ``tick``."""
        kind = "forecast" if ahead else "share"
        data = (ep.forecasts if ahead else ep.shares).get((p, t))
        if t > tick or data is None:
            raise stop(ep.index, tick, f"agent {i} acted on agent {p}'s {kind} for tick {t}, "
                       f"which agent {p} had not made by then")
        return data


def _through_a_checkpoint(state: Payload) -> Payload:
    """An agent's saved state as its process reads it back from its checkpoint file."""
    buf = io.BytesIO()
    write_checkpoint(buf, state, "", 0, 0)
    buf.seek(0)
    return read_checkpoint(buf)[3]


def first_difference(replayed: Path, recorded: Path) -> str | None:
    """Where two traces first differ (the episode, tick, agent and column), or None."""
    with replayed.open(encoding="utf-8") as a, recorded.open(encoding="utf-8") as b:
        ours, theirs = csv.reader(a), csv.reader(b)
        header = next(ours)
        if next(theirs, None) != header:
            return "trace.csv's columns are not this scenario's"
        for row in ours:
            other = next(theirs, None)
            where = dict(zip(header, row, strict=True))
            at = (int(where["episode"]), int(where["tick"]))
            if other is None:
                return str(stop(*at, "the recorded trace ends here"))
            if other != row:
                col = next((k for k, x, y in zip(header, row, other, strict=False) if x != y),
                           "the number of fields")
                got = dict(zip(header, other, strict=False)).get(col)
                return str(stop(*at, f"agent {where['agent']}'s {col} replays as "
                                     f"{where.get(col)!r}, recorded {got!r}"))
        extra = next(theirs, None)
        if extra is not None:
            return f"the recorded trace goes on after the replay's end (at {extra[:2]})"
    return None


@dataclass
class ReplayResult:
    """What a replay found."""

    run_id: str
    episodes: list[dict[str, Any]]
    ticks: int
    actions: int  # every action the agents took (in decisions.csv)
    on_time: int  # those the world used

    def as_dict(self) -> dict[str, Any]:
        """The ``--json`` document."""
        return {"run_id": self.run_id, "identical": True, "ticks": self.ticks,
                "actions": self.actions, "on_time": self.on_time,
                "episodes": self.episodes}


def replay(run_dir: Path) -> ReplayResult:
    """Replay the run in ``run_dir``; raise a :class:`ReplayError` where it differs."""
    rec = read_run(run_dir)
    with tempfile.TemporaryDirectory() as tmp:
        trace_path = Path(tmp) / "trace.csv"
        play = Replay(rec.cfg, rec.run_id, trace_path, rec.decided)
        play.run(list[int | None](rec.ticks))
        differs = first_difference(trace_path, run_dir / "trace.csv")
        if differs is not None:
            raise ReplayError(differs)
        episodes = _metrics(rec.cfg, trace_path, run_dir, Path(tmp))
    return ReplayResult(rec.run_id, episodes, sum(rec.ticks), play.actions, play.on_time)


def _metrics(cfg: ExperimentConfig, trace_path: Path, run_dir: Path, tmp: Path
             ) -> list[dict[str, Any]]:
    """The replay's metrics, checked against the recorded ones (as JSON, exactly)."""
    measure = cfg.plugin.metrics
    if measure is None:
        return []
    episodes = measure(cfg.world, cfg.learner, trace_path, cfg.seed)
    recorded_path = run_dir / "metrics.json"
    if recorded_path.exists():
        write_json(tmp / "metrics.json", {"episodes": episodes})
        ours = _json(tmp / "metrics.json")["episodes"]
        theirs = _json(recorded_path).get("episodes")
        if ours != theirs:
            raise ReplayError(f"{recorded_path}: the replayed metrics differ from the "
                              f"recorded ones although the traces are equal")
    return episodes


def play_lockstep(cfg: ExperimentConfig, out: Path) -> list[dict[str, Any]]:
    """Run ``cfg`` in lock-step on the paper's network in this process, without messages:
    the same world and agents as a run over Zenoh, the same trace (``out/trace.csv``) and
    metrics, at the speed of the scenario's own code. Returns the metrics per episode."""
    if not cfg.network.ideal:
        raise ReplayError("a lock-step run in process plays the paper's network only (a "
                          "complete, lossless graph); run other networks with decoynet run")
    out.mkdir(parents=True, exist_ok=True)
    Replay(cfg, "inprocess", out / "trace.csv", None).run([None] * cfg.episodes)
    measure = cfg.plugin.metrics
    return [] if measure is None else measure(cfg.world, cfg.learner, out / "trace.csv",
                                              cfg.seed)
