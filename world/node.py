"""The world process: a thin asyncio shell around any :class:`~world.protocol.World`.

It tells each agent only what that agent senses, collects every agent's action, steps the
world and records the trace. It never looks inside a payload beyond checking it against
the scenario's schema. Readiness is a handshake of liveliness tokens: the world announces
the run's configuration to every agent that appears, and starts when every agent says it
is ready.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections import Counter
from collections.abc import Hashable
from dataclasses import asdict, dataclass, field
from typing import Any

from comms.blame import Blame
from comms.codec import decode_delivery, encode
from comms.errors import (
    MalformedMessage,
    ScenarioFailed,
    count_malformed,
    tell_again,
)
from comms.keys import Keys
from comms.messages import (
    EXAMPLE_CHARS,
    LINK_COUNTS,
    TIMING_REASONS,
    Action,
    EpisodeEnd,
    Info,
    LinkReport,
    Observation,
    Progress,
    Resend,
    Shutdown,
    Start,
)
from comms.params import RuntimeParams
from comms.payload import check
from comms.transport import (
    WAKE,
    Delivery,
    Subscription,
    Transport,
    peak_rss_mib,
    process_cpu_s,
    rss_mib,
)
from world.errors import NotReady, TeamGone
from world.protocol import World
from world.recorder import TraceWriter, snapshot

log = logging.getLogger(__name__)

#: A tick's trace, as :meth:`world.recorder.TraceWriter.write_tick` takes it: the episode,
#: the tick, the world's columns, each agent's action (None: none in time), whether late.
_Recorded = tuple[int, int, dict[str, Any], list[Action | None], list[bool]]

#: The world's clock for ticks, deadlines and jitter. Not the event loop's ``time()``:
#: uvloop's is cached once per loop iteration, to the millisecond.
clock = time.perf_counter


#: How often, in seconds, the world says how far a long episode has come.
PROGRESS_EVERY_S = 2.0
#: How soon, in seconds, it says so after refusing an action for a reason not said yet.
REFUSAL_NEWS_S = 0.25

#: How often a world that waits for its agents says which it waits for.
READY_REMINDER_S = 5.0


@dataclass
class EpisodeReport:
    """What happened in one episode, beside the trace."""

    episode: int
    seed: int
    ticks: int = 0
    late_actions: int = 0
    late_by_agent: list[int] = field(default_factory=list)
    max_tick_jitter_ms: float = 0.0
    wall_s: float = 0.0
    cpu_s: float = 0.0
    rss_mib: float = 0.0  # the world process's resident memory at the episode's end
    complete: bool = False  # played to its end (not cut short by a stopped run)
    paused_s: float = 0.0  # how long it waited with every agent gone
    # Of wall_s, the agents' turns: each tick from its observations out to its actions
    # taken in and checked (or their deadline; paused_s among it), the world recording the
    # tick before meanwhile. The rest is the world's own turn: stepping and observing.
    agents_turn_s: float = 0.0

    @property
    def ticks_per_s(self) -> float:
        """Ticks per second of wall clock."""
        return self.ticks / self.wall_s if self.wall_s > 0 else 0.0


@dataclass
class WorldReport:
    """What the world process reports at the end of a run."""

    episodes: list[EpisodeReport] = field(default_factory=list)
    rejected: Counter[str] = field(default_factory=Counter)
    rejected_examples: dict[str, str] = field(default_factory=dict)  # reason → the first
    complete: bool = False
    stopped: str = ""  # why the run stopped before its end, if it did
    by_pair: dict[str, dict[str, int]] = field(default_factory=dict)
    outages: list[dict[str, Any]] = field(default_factory=list)
    resends: list[dict[str, Any]] = field(default_factory=list)  # lock-step: asked again
    rejected_by_agents: Counter[str] = field(default_factory=Counter)
    agent_published: int = 0
    agent_published_bytes: int = 0
    agent_peak_rss_mib: float = 0.0
    agent_cpu_s: float = 0.0
    agent_received: int = 0
    decoy_rss_mib: dict[str, list[float]] = field(default_factory=dict)  # by process
    world_received: int = 0
    world_published: int = 0
    world_published_bytes: int = 0
    world_peak_rss_mib: float = 0.0
    tick_jitter_ms: list[float] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        """A JSON-ready summary."""
        refused = self.rejected + self.rejected_by_agents
        return {
            "complete": self.complete,
            "stopped": self.stopped,
            "episodes": [asdict(e) for e in self.episodes],
            "rejected": {k: v for k, v in refused.items() if k not in TIMING_REASONS},
            "late_or_early": {k: v for k, v in refused.items() if k in TIMING_REASONS},
            "rejected_by_world": dict(self.rejected),
            "rejected_examples": self.rejected_examples,
            "rejected_by_agents": dict(self.rejected_by_agents),
            "outages": self.outages,
            "resends": self.resends,
            # None, not zeros, when no agent reported its links (an interrupted run).
            "links": self.link_totals() if self.by_pair else None,
            "links_by_pair": self.by_pair,
            "tick_jitter_ms": self.tick_jitter_ms,
            "rss_mib_by_episode": {"world": [e.rss_mib for e in self.episodes],
                                   **self.decoy_rss_mib},
            "traffic": {
                "world_published": self.world_published,
                "world_published_bytes": self.world_published_bytes,
                "agents_published": self.agent_published,
                "agents_published_bytes": self.agent_published_bytes,
                "world_peak_rss_mib": self.world_peak_rss_mib,
                "agent_peak_rss_mib": self.agent_peak_rss_mib,
                "world_cpu_s": sum(e.cpu_s for e in self.episodes),
                "agents_cpu_s": self.agent_cpu_s,
                "world_received": self.world_received,
                "agents_received": self.agent_received,
            },
        }

    def link_totals(self) -> dict[str, int]:
        """Counts over every link and episode."""
        return {k: sum(v[k] for v in self.by_pair.values()) for k in LINK_COUNTS}

    def add_links(self, report: LinkReport) -> None:
        """Add one agent's counts of its incoming links, and what its process refused."""
        self.rejected_by_agents.update(report.rejected)
        self.agent_published += report.published
        self.agent_published_bytes += report.published_bytes
        self.agent_peak_rss_mib = max(self.agent_peak_rss_mib, report.peak_rss_mib)
        self.agent_cpu_s += report.cpu_s
        self.agent_received += report.received
        if report.rss_mib > 0.0:  # the first agent of each process reports its memory
            self.decoy_rss_mib.setdefault(f"agent-{report.agent}", []).append(report.rss_mib)
        for src, *counts in report.rows:
            row = self.by_pair.setdefault(f"{src}->{report.agent}", dict.fromkeys(LINK_COUNTS, 0))
            for k, c in zip(LINK_COUNTS, counts, strict=True):
                row[k] += c


class WorldNode:
    """Serves one run of ``world``: handshake, episodes, shutdown.

    Args:
        transport: the network.
        world: the scenario's world.
        info: the run's configuration, announced to every agent that appears.
        runtime: lock-step or real time, and the deadlines.
        trace: where each tick is recorded (None: nowhere).

    Attributes:
        set_up: set once every agent is ready, before the first episode.
        warm: set once the first tick is played: what the set-up and that tick made (the
            world, and whatever it compiles or loads as it starts) lives as long as the
            run.
    """

    def __init__(self, transport: Transport, world: World, info: Info,
                 runtime: RuntimeParams, trace: TraceWriter | None = None) -> None:
        self.t = transport
        self.keys = Keys(info.run)
        self.world = world
        self.schema = world.schema
        self.n_agents = world.n_agents
        self.runtime = runtime
        self.trace = trace
        self._obs_keys = [self.keys.obs(i) for i in range(self.n_agents)]
        self.seed = info.seed
        self.n_episodes = info.episodes
        self.report = WorldReport()
        self.info = encode(info)
        self._in = {name: Blame(info.scenario, f"World.{name}")
                    for name in ("reset", "observe", "record", "done", "step")}
        self._actions: Subscription | None = None
        self._present: set[int] = set()
        self._obs: list[bytes] = []  # this tick's observations, to send again if asked
        self._asked: set[tuple[int, int]] = set()  # (episode, tick) asked again
        self._told: Counter[Hashable] = Counter()  # refusals logged, by sender, reason
        self._refusal_news = False  # a reason of refusal not yet said in a progress
        self._all_left = asyncio.Event()
        self.set_up = asyncio.Event()
        self.warm = asyncio.Event()
        self._someone_back = asyncio.Event()
        self._link_report = asyncio.Event()
        self._reported: dict[int, set[int]] = {}
        self._now_episode = -1
        self._now_tick = 0
        self._origin = 0.0  # real time: when this episode's tick 0 was due (pauses added)

    async def serve(self) -> WorldReport:
        """Run the handshake and every episode; publish the shutdown on every exit path.

        After the shutdown the world waits (briefly) for the agents to leave, so that none
        of them sees the world go before it has heard that the run is over.
        """
        n = self.n_agents
        self._actions = self.t.subscribe(self.keys.actions)
        alive = self.t.watch_tokens(self.keys.alive_agents)
        ready = self.t.watch_tokens(self.keys.ready_agents)
        reports = self.t.subscribe(self.keys.link_reports)
        self.t.declare_token(self.keys.alive_world)
        for i in range(n):  # declared before the first tick, which would wait for them
            self.t.advertise(self.keys.obs(i))
        async with asyncio.TaskGroup() as tg:
            announcer = tg.create_task(self._announce(alive), name="world-announce")
            counter = tg.create_task(self._count_links(reports), name="world-links")
            # No await in a finally: compiled (experiments.native), one would resurrect
            # an exception long handled.
            try:
                try:
                    await self._wait_ready(ready, n)
                    self.set_up.set()
                    for e in range(self.n_episodes):
                        await self._episode(e)
                    self.report.complete = True
                except (TeamGone, ScenarioFailed) as exc:
                    self.report.stopped = str(exc)
                    raise
                finally:
                    self.t.publish(self.keys.control, encode(Shutdown(
                        complete=self.report.complete,
                        reason=self.report.stopped or ("" if self.report.complete
                                                       else "interrupted"),
                    )))
                await self._agents_leave()  # the run complete
            finally:
                announcer.cancel()
                counter.cancel()
                while (d := reports.get_nowait()) is not None:  # what is queued still counts
                    self._on_links(d)
                self.report.world_received = self._actions.received
                self.report.world_published = self.t.published
                self.report.world_published_bytes = self.t.published_bytes
                self.report.world_peak_rss_mib = peak_rss_mib()
        return self.report

    async def _agents_leave(self) -> None:
        """Wait for the agents still here to leave, each once it has reported its links for
        the last episode (its report and its leaving travel separately, so both)."""
        last = self.n_episodes - 1
        staying = set(self._present)
        with contextlib.suppress(TimeoutError):
            async with asyncio.timeout(self.runtime.leave_timeout_s):
                await self._all_left.wait()
                while not staying <= self._reported.get(last, set()):
                    self._link_report.clear()
                    await self._link_report.wait()

    async def _announce(self, alive: Subscription) -> None:
        async for d in alive:
            idx = self.keys.agent_of(d.key)
            if idx is None or idx >= self.n_agents:  # no agent of this run
                continue
            if d.alive:
                log.info("agent token %s: announcing the run", d.key)
                self._present.add(idx)
                self._all_left.clear()
                self._someone_back.set()
                self.t.publish(self.keys.info, self.info)
                for outage in self.report.outages:
                    if outage["agent"] == idx and outage["to_tick"] is None:
                        outage["token_back_tick"] = self._now_tick
            else:
                self._present.discard(idx)
                if not self._present:
                    self._all_left.set()
                if self._now_episode >= 0 and not self.report.complete:
                    log.warning("agent %d left at episode %d tick %d", idx,
                                self._now_episode, self._now_tick)
                    self.report.outages.append({
                        "agent": idx, "episode": self._now_episode,
                        "from_tick": self._now_tick,
                        "to_episode": None, "to_tick": None})
                if self._actions is not None:  # wake a collection waiting for it
                    self._actions.wake()

    async def _count_links(self, sub: Subscription) -> None:
        async for d in sub:
            self._on_links(d)

    def _on_links(self, d: Delivery) -> None:
        try:
            msg = decode_delivery(d)
        except MalformedMessage as exc:
            count_malformed(self.report.rejected, exc, log)
            return
        if not isinstance(msg, LinkReport) or self.keys.agent_of(d.key) != msg.agent:
            self.report.rejected["wrong_key"] += 1
        elif msg.agent in self._reported.setdefault(msg.episode, set()):
            self.report.rejected["duplicate"] += 1  # an episode is reported once
        else:
            self.report.add_links(msg)
            self._reported[msg.episode].add(msg.agent)
            self._link_report.set()

    async def _wait_ready(self, ready: Subscription, n: int) -> None:
        """Wait for every agent's ready token; say every few seconds which are missing and
        why, and name them when the wait times out."""
        seen: set[int] = set()
        deadline = clock() + self.runtime.ready_timeout_s
        while len(seen) < n:
            if clock() >= deadline:
                raise NotReady(f"not every agent was ready after "
                               f"{self.runtime.ready_timeout_s} s: {self._why_not(seen, n)}")
            try:
                async with asyncio.timeout(min(READY_REMINDER_S, deadline - clock())):
                    while len(seen) < n:
                        d = await ready.get()
                        idx = self.keys.agent_of(d.key)
                        if idx is not None and idx < n:
                            (seen.add if d.alive else seen.discard)(idx)
            except TimeoutError:
                log.warning("run %s waits for its agents: %s", self.keys.run,
                            self._why_not(seen, n))
        log.info("all %d agents ready", n)

    def _why_not(self, ready: set[int], n: int) -> str:
        """Which agents are not ready, and what the world last heard of each."""
        never = sorted(set(range(n)) - self._present - ready)
        waiting = sorted(self._present - ready)
        parts = []
        if never:
            parts.append(f"agents {never} never joined (no agent with that --id has reached "
                         f"this world with run id {self.keys.run!r})")
        if waiting:
            parts.append(f"agents {waiting} joined but are not ready (each waits to see "
                         f"every other agent)")
        return "; ".join(parts) or "every agent is ready"

    def _accept(self, d: Delivery, episode: int, tick: int) -> Action | None:
        key = d.key
        try:
            msg = decode_delivery(d)
        except MalformedMessage as exc:
            count_malformed(self.report.rejected, exc, log)
            return None
        if not isinstance(msg, Action):
            self.report.rejected["wrong_kind"] += 1
            return None
        refused = self._refusal(msg, key)
        if refused is None and (msg.episode != episode or msg.tick != tick):
            if self.trace is not None:
                self.trace.write_late(msg)  # what the agent did all the same, for a replay
            if (msg.episode, msg.tick) in self._asked:
                return None  # an answer to a request of ours, overtaken: not bad input
            self.report.rejected["stale"] += 1
            return None
        if refused is not None:
            self._refuse(msg, *refused)
            return None
        return msg

    def _refusal(self, msg: Action, key: str) -> tuple[str, str] | None:
        """Why an action is refused, whatever its tick (a countable reason, and what was
        wrong), or None."""
        src = msg.agent
        if self.keys.agent_of(key) != src:
            return "wrong_key", f"agent {src}'s action on {key}"
        if src >= self.n_agents:
            return "out_of_range", f"agent {src}, of a run of {self.n_agents}"
        if msg.schema_name != self.schema.name or msg.schema_version != self.schema.version:
            return "wrong_schema", (f"schema {msg.schema_name} {msg.schema_version}, the "
                                    f"run's is {self.schema.name} {self.schema.version}")
        why = check(msg.data, self.schema.action)
        if why is not None:
            return "bad_payload", f"action {why}"
        why = check(msg.report, self.schema.report, partial=True)
        if why is not None:
            return "bad_payload", f"report {why}"
        n, me, now = self.n_agents, src, msg.tick
        for peer, tick, _ in msg.heard:  # a loop: 8 times faster than zip(*heard) for 4
            if peer >= n or peer == me or tick > now:
                # a peer the run lacks, itself, or a share from its future
                return "bad_heard", f"heard {list(msg.heard)} at tick {msg.tick}"
        return None

    def _say_progress(self, episode: int, tick: int) -> None:
        """Say how far the run has come, with what it refused so far, for the launcher and
        watchers (and the run's configuration again, for watchers that came late)."""
        rep = self.report
        self.t.publish(self.keys.control, encode(Progress(
            episode=episode, tick=tick, rejected=dict(rep.rejected),
            rejected_examples={r: e[:EXAMPLE_CHARS] for r, e in
                               rep.rejected_examples.items()})))
        self.t.publish(self.keys.info, self.info)
        self._refusal_news = False

    def _refuse(self, msg: Action, reason: str, why: str) -> None:
        """Count a refused action; say why the first times per sender and reason, and keep
        the first example of each reason for ``world.json``."""
        self.report.rejected[reason] += 1
        example = f"agent {msg.agent}, episode {msg.episode} tick {msg.tick}: {why}"
        if reason not in self.report.rejected_examples:
            self.report.rejected_examples[reason] = example
            self._refusal_news = True
        end = tell_again(self._told, (msg.agent, reason))
        if end is not None:
            log.warning("refused an action (%s) of %s%s", reason, example, end)

    async def _collect(self, episode: int, tick: int, deadline: float,
                       resend: bool) -> dict[int, Action]:
        """The actions for ``tick`` of every present agent, or those in by ``deadline``
        (with ``resend``, as lock-step does, asking again every ``resend_after_s``)."""
        got: dict[int, Action] = {}
        while True:
            ask_at = min(deadline, clock() + self.runtime.resend_after_s) if resend else deadline
            if await self._gather(got, episode, tick, ask_at):
                return got
            missing = sorted((self._present & set(range(self.n_agents))) - got.keys())
            if ask_at >= deadline or not missing:
                return got
            self._ask_again(episode, tick, missing)

    async def _gather(self, got: dict[int, Action], episode: int, tick: int, until: float
                      ) -> bool:
        """Add the actions that arrive by ``until`` to ``got``; whether every present
        agent's is in."""
        actions = self._actions
        assert actions is not None
        everyone = set(range(self.n_agents))
        due = False

        def ring() -> None:  # a timer, not a timeout scope: the cheaper, once a tick
            nonlocal due
            due = True
            actions.wake()

        timer = asyncio.get_running_loop().call_later(max(0.0, until - clock()), ring)
        try:
            # Wait for the agents that are present, not for those gone, woken once their
            # actions are all in (if none went astray).
            while not (self._present & everyone) <= got.keys():
                if due:
                    return False
                await actions.wait(len((self._present & everyone) - got.keys()))
                self._take_actions(got, episode, tick)
            return True
        finally:
            timer.cancel()

    def _take_actions(self, got: dict[int, Action], episode: int, tick: int) -> None:
        """Add the actions for ``tick`` waiting in the subscription to ``got``."""
        assert self._actions is not None
        for d in self._actions.take():
            if d is WAKE:  # an agent left: the caller looks again at who is here
                continue
            msg = self._accept(d, episode, tick)
            if msg is not None:
                got[msg.agent] = msg
                if self.report.outages:
                    self._close_outage(msg.agent)

    def _close_outage(self, agent: int) -> None:
        """An agent that had left acts again: its outage ends at this tick."""
        for outage in self.report.outages:
            if outage["agent"] == agent and outage["to_tick"] is None:
                outage["to_tick"] = self._now_tick
                outage["to_episode"] = self._now_episode
                log.warning("agent %d back at episode %d tick %d", agent, self._now_episode,
                            self._now_tick)

    def _observe(self, episode: int) -> None:
        w, name, version = self.world, self.schema.name, self.schema.version
        with self._in["observe"]:
            sensed = [w.observe(i) for i in range(self.n_agents)]
        self._obs = [encode(Observation(schema_name=name, schema_version=version,
                                       episode=episode, tick=w.tick, agent=i, data=data))
                     for i, data in enumerate(sensed)]
        for key, payload in zip(self._obs_keys, self._obs, strict=True):
            self.t.publish(key, payload)

    def _ask_again(self, episode: int, tick: int, missing: list[int]) -> None:
        """Lock-step: the actions of ``missing`` are overdue; send their observations again
        and ask every agent to send again what it sent for this tick (counted)."""
        log.info("episode %d tick %d: no action yet from %s; asking again", episode, tick,
                 missing)
        self.report.resends.append({"episode": episode, "tick": tick, "agents": missing})
        self._asked.add((episode, tick))
        self.t.publish(self.keys.control, encode(Resend(episode=episode, tick=tick,
                                                        agents=tuple(missing))))
        for i in missing:
            self.t.publish(self.keys.obs(i), self._obs[i])

    async def _episode(self, episode: int) -> None:
        w, n = self.world, self.n_agents
        seed = self.seed + episode
        rep = EpisodeReport(episode=episode, seed=seed, late_by_agent=[0] * n)
        self.report.episodes.append(rep)
        self.t.publish(self.keys.control, encode(Start(episode=episode, seed=seed)))
        period = w.dt_s / self.runtime.speed
        t0 = self._origin = clock()
        cpu0 = process_cpu_s()
        with self._in["reset"]:
            w.reset(seed)
        said_at = t0
        self._now_episode = episode
        # A tick's trace is written once the next tick's observations are out: the agents
        # work on them meanwhile (a lock-step tick waits for neither).
        recorded: _Recorded | None = None
        try:
            while True:
                tick = self._now_tick = w.tick
                if self.runtime.realtime:
                    jitter = (clock() - (self._origin + tick * period)) * 1e3
                    self.report.tick_jitter_ms.append(jitter)
                    rep.max_tick_jitter_ms = max(rep.max_tick_jitter_ms, jitter)
                self._observe(episode)
                turn = clock()
                self._write(recorded)
                # The tick's record is taken while the agents work on its observations:
                # nothing changes the world between its observations and its step.
                record, recorded = self._snapshot(), None
                if clock() >= said_at + (REFUSAL_NEWS_S if self._refusal_news
                                         else PROGRESS_EVERY_S):
                    said_at = clock()
                    self._say_progress(episode, tick)
                got = await self._actions_for(episode, tick, period)
                rep.agents_turn_s += clock() - turn
                late = [i not in got for i in range(n)]
                for i in range(n):
                    rep.late_by_agent[i] += late[i]
                rep.late_actions += sum(late)
                if record is not None:
                    recorded = episode, tick, record, [got.get(i) for i in range(n)], late
                rep.ticks = tick + 1  # ticks played, the first being tick 0
                self.warm.set()
                with self._in["done"]:
                    over = w.done()
                if not over:
                    with self._in["step"]:
                        w.step([got[i].data if i in got else None for i in range(n)])
                if self.runtime.realtime:  # every tick lasts its period, the last too
                    await _until(self._origin + rep.ticks * period)
                if over:
                    break
        finally:
            self._write(recorded)
        rep.wall_s = clock() - t0
        rep.cpu_s = process_cpu_s() - cpu0
        rep.rss_mib = rss_mib()
        rep.complete = True
        self.t.publish(self.keys.control, encode(EpisodeEnd(
            episode=episode, ticks=rep.ticks, late_actions=rep.late_actions,
            actions=rep.ticks * n, max_tick_jitter_ms=rep.max_tick_jitter_ms)))
        log.info("episode %d ended after %d ticks (%d late actions)", episode, rep.ticks,
                 rep.late_actions)

    def _snapshot(self) -> dict[str, Any] | None:
        """What the trace keeps of the world at this tick (its columns copied: a world may
        step its arrays in place); None when nothing is traced."""
        if self.trace is None:
            return None
        with self._in["record"]:
            return snapshot(self.world.record())

    def _write(self, recorded: _Recorded | None) -> None:
        """Write a tick's trace (its record, :meth:`_snapshot`, and actions), if there is one."""
        if recorded is not None and self.trace is not None:
            self.trace.write_tick(*recorded)

    async def _actions_for(self, episode: int, tick: int, period: float) -> dict[int, Action]:
        """The actions for ``tick`` of every agent present: in real time, those in before
        the next tick is due; in lock-step, up to the deadline, asking again for those
        overdue. Either way the world steps as soon as they are all in. With every agent
        gone, the tick waits for one to come back (:meth:`_rejoined`)."""
        if self.runtime.realtime:
            # Stop collecting a little before the boundary, so that recording and stepping
            # are done when the next tick is due.
            margin = min(0.002, period / 4)
            got = await self._collect(episode, tick, self._origin + (tick + 1) * period - margin,
                                      False)
        else:
            got = await self._collect(episode, tick, clock() + self.runtime.action_deadline_s,
                                      True)
        if got or self._present:
            return got
        return await self._rejoined(episode, tick)

    async def _rejoined(self, episode: int, tick: int) -> dict[int, Action]:
        """Every agent has left: nobody plays ``tick``, so it waits, its episode's clock
        stopped, until an agent that comes back acts on it (asked again as in lock-step),
        for up to ``rejoin_timeout_s``.

        Raises:
            TeamGone: nobody came back in time; it names who left when.
        """
        start = clock()
        timeout_s = self.runtime.rejoin_timeout_s
        log.warning("episode %d tick %d: every agent has left; the run waits up to %g s for "
                    "one to come back", episode, tick, timeout_s)
        try:
            async with asyncio.timeout(timeout_s):
                while True:
                    while not self._present:
                        self._someone_back.clear()
                        await self._someone_back.wait()
                    got = await self._collect(episode, tick,
                                              clock() + self.runtime.action_deadline_s, True)
                    if got:
                        break
        except TimeoutError:
            raise TeamGone(f"every agent had left by episode {episode} tick {tick} and none "
                           f"came back within {timeout_s:g} s "
                           f"(runtime.rejoin_timeout_s): {self._who_left()}") from None
        paused = clock() - start
        self._origin += paused
        self.report.episodes[-1].paused_s += paused
        log.warning("episode %d tick %d: agents %s back after %.1f s", episode, tick,
                    sorted(got), paused)
        return got

    def _who_left(self) -> str:
        """Each agent gone now, and when it left."""
        return ", ".join(f"agent {o['agent']} left at episode {o['episode']} tick "
                         f"{o['from_tick']}" for o in self.report.outages
                         if o["to_tick"] is None)


async def _until(when: float) -> None:
    """Return at :func:`clock` time ``when``, to a few microseconds: event-loop timers round
    to the millisecond, so the last 1.5 ms are slept in the thread (the kernel's timers are
    finer) and only the last tenth of a millisecond spun. What the real-time jitter target
    (p99 < 2 ms) needs, measured in pairs of 200-tick runs at speed-up 1: p99 0.77 and
    0.60 ms so, 1.82 and 2.33 ms with the event loop's sleep alone. The loop is held only
    then, once every action of the tick is in or too late; what arrives waits for it."""
    early = when - clock() - 0.0015
    if early > 0:
        await asyncio.sleep(early)
    rest = when - clock() - 0.0001
    if rest > 0:
        time.sleep(rest)
    while clock() < when:
        pass
