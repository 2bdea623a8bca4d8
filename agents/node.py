"""The decoy process: a thin asyncio shell around :mod:`agents.decoy`.

A process hosts one decoy or several (as asyncio tasks sharing one session). Each decoy
hears from the world only what it senses, shares its own state with the other decoys,
waits for theirs (up to a deadline), learns from the step just taken exactly as the
in-process runner does, and sends its next heading to the world.

Handshake: subscribe, declare ``alive/agent/<i>``; on the world's ``Info`` (which it sends
to every decoy that appears) learn the run's configuration; once every other decoy's
``alive`` token is seen, declare ``ready/agent/<i>``.
"""

from __future__ import annotations

import asyncio
import logging
import os
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from agents import decoy
from agents.inbox import Inbox
from agents.params import LearnerParams
from agents.seeding import agent_draws, run_seeds
from comms.codec import decode, encode
from comms.errors import MalformedMessage
from comms.keys import Keys
from comms.links import UnreliableLinks
from comms.messages import (
    Action,
    AgentState,
    EpisodeEnd,
    Info,
    LinkReport,
    Message,
    Observation,
    PeerState,
    Shutdown,
    Start,
)
from comms.params import NetworkParams
from comms.topology import Adjacency, adjacency
from comms.transport import Subscription, Token, Transport, peak_rss_mib, process_cpu_s
from world import dynamics as dyn
from world.params import WorldParams

log = logging.getLogger(__name__)


class WorldGone(RuntimeError):
    """The world process disappeared before the run ended."""


class BadAssignment(ValueError):
    """This process was asked to host a decoy the run does not have."""


@dataclass
class AgentStats:
    """Counters of one process, reported at exit."""

    rejected: Counter[str] = field(default_factory=Counter)
    stale_peer_ticks: int = 0
    episodes: int = 0
    resumed: int = 0
    skipped_obs: int = 0


class Signal:
    """Wakes every coroutine waiting for a condition to become true (one event loop)."""

    def __init__(self) -> None:
        self._event = asyncio.Event()

    def notify(self) -> None:
        """Wake the waiters, who check their condition again."""
        self._event.set()
        self._event = asyncio.Event()

    async def wait_for(self, predicate: Callable[[], bool]) -> None:
        """Return once ``predicate()`` is true."""
        while not predicate():
            await self._event.wait()


class AgentProcess:
    """Hosts the decoys ``ids`` of run ``run`` on ``transport``."""

    def __init__(self, transport: Transport, run: str, ids: Sequence[int],
                 checkpoint_dir: Path | None = None) -> None:
        if not ids:
            raise BadAssignment("a decoy process needs at least one decoy id")
        self.t = transport
        self.keys = Keys(run)
        self.ids = sorted(set(ids))
        self.stats = AgentStats()
        self.checkpoint_dir = checkpoint_dir
        self.info: Info | None = None
        self.world: WorldParams | None = None
        self.learner: LearnerParams | None = None
        self.network = NetworkParams()
        self._adjacency: tuple[Adjacency, dict[tuple[int, int], dict[str, object]]] | None = None
        self._inboxes: dict[tuple[int, int], Inbox] = {}
        self._changed = Signal()
        self._reported: Counter[str] = Counter()
        self._sent = (0, 0)
        self._cpu_mark = process_cpu_s()
        self._present: set[int] = set()
        self._info_ready = asyncio.Event()
        self._obs: dict[int, asyncio.Queue[Observation]] = {i: asyncio.Queue() for i in self.ids}
        self._done = asyncio.Event()
        self._tokens: list[Token] = []
        self._initial: dyn.WorldState | None = None

    def _decode(self, payload: bytes, key: str) -> Message | None:
        try:
            return decode(payload, key)
        except MalformedMessage as exc:
            self.stats.rejected[exc.reason] += 1
            log.warning("%s", exc)
            return None

    async def serve(self) -> AgentStats:
        """Join the run, play every episode, leave on the world's shutdown."""
        # Only this process's own observations: never every decoy's.
        world_subs = [self.t.subscribe(self.keys.info), self.t.subscribe(self.keys.control),
                      *(self.t.subscribe(self.keys.obs(i)) for i in self.ids)]
        states = self.t.subscribe(self.keys.states)
        world_token = self.t.watch_tokens(self.keys.alive_world)
        alive = self.t.watch_tokens(self.keys.alive_agents)
        self._tokens = [self.t.declare_token(self.keys.alive_agent(i)) for i in self.ids]
        try:
            async with asyncio.TaskGroup() as tg:
                tasks = [
                    *(tg.create_task(self._read_world(sub), name=f"agent-world-reader-{k}")
                      for k, sub in enumerate(world_subs)),
                    tg.create_task(self._read_states(states), name="agent-state-reader"),
                    tg.create_task(self._watch_world(world_token), name="agent-world-watch"),
                    tg.create_task(self._watch_peers(alive), name="agent-peers"),
                    tg.create_task(self._get_ready(), name="agent-ready"),
                ]
                decoys = [tg.create_task(self._play(i), name=f"decoy-{i}") for i in self.ids]
                await self._done.wait()
                for task in [*tasks, *decoys]:
                    task.cancel()
        finally:
            for token in self._tokens:  # leave the run: the world waits for this
                token.close()
        return self.stats

    async def _read_world(self, sub: Subscription) -> None:
        async for d in sub:
            msg = self._decode(d.payload, d.key)
            if isinstance(msg, Info):
                self._set_info(msg)
            elif isinstance(msg, Observation):
                if msg.agent in self._obs and self.keys.agent_of(d.key) == msg.agent:
                    self._obs[msg.agent].put_nowait(msg)
                else:
                    self.stats.rejected["wrong_key"] += 1
            elif isinstance(msg, Shutdown):
                log.info("world shut the run down (complete=%s)", msg.complete)
                self._done.set()
            elif isinstance(msg, EpisodeEnd):
                self._report_links(msg.episode)
            elif isinstance(msg, Start):
                self._cpu_mark = process_cpu_s()
                log.debug("%s", msg)
            elif msg is not None:
                self.stats.rejected["wrong_kind"] += 1

    def _set_info(self, msg: Info) -> None:
        if self.info is not None:
            return
        bad = [i for i in self.ids if i >= msg.n_agents]
        if bad:
            raise BadAssignment(f"decoys {bad} requested, but the run has {msg.n_agents} "
                                f"(ids 0..{msg.n_agents - 1})")
        self.world = WorldParams.model_validate(msg.world)
        self.learner = LearnerParams.model_validate(msg.learner)
        self.network = NetworkParams.model_validate(msg.network)
        if not self.network.ideal:
            self._adjacency = adjacency(self.network.topology, msg.n_agents, msg.seed)
        self._initial = dyn.initial(self.world, batch=1)
        self.info = msg
        self._info_ready.set()

    def _inbox(self, i: int, episode: int) -> Inbox:
        box = self._inboxes.get((i, episode))
        if box is None:
            assert self.info is not None and self.world is not None
            links = None
            if self._adjacency is not None:
                seq = run_seeds(self.info.seed + episode, self.info.n_agents).links
                seed = int(seq.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))
                adj, settings = self._adjacency
                links = UnreliableLinks(self.network.faults, adj, settings, seed,
                                        self.world.dt_s)
            box = Inbox(me=i, n=self.info.n_agents, world=self.world, network=self.network,
                        links=links, hold=self._hold if self.info.realtime else None)
            self._inboxes[(i, episode)] = box
        return box

    def _hold(self, delay_ms: float, msg: AgentState, delay_ticks: int) -> None:
        """Real time: deliver ``msg`` to its inboxes ``delay_ms`` from now."""
        loop = asyncio.get_running_loop()
        loop.call_later(delay_ms / 1000.0, self._release, msg, delay_ticks)

    def _release(self, msg: AgentState, delay_ticks: int) -> None:
        delivered = False
        for i in self.ids:
            box = self._inboxes.get((i, msg.episode))
            if box is not None and i != msg.agent:
                delivered |= box.route(msg, delay_ticks)
        if delivered:
            self._changed.notify()

    def _report_links(self, episode: int) -> None:
        """At an episode's end: each decoy's link counts, and what this process refused."""
        rejected = self.stats.rejected - self._reported
        self._reported = self.stats.rejected.copy()
        sent, sent_bytes = self.t.published - self._sent[0], self.t.published_bytes - self._sent[1]
        self._sent = (self.t.published, self.t.published_bytes)
        cpu = process_cpu_s()
        cpu_s, self._cpu_mark = cpu - self._cpu_mark, cpu
        for i in self.ids:
            box = self._inboxes.pop((i, episode), None)
            rows = () if box is None else tuple(
                c.row(src) for src, c in sorted(box.counts.items()))
            self.t.publish(self.keys.links(i), encode(LinkReport(
                episode=episode, agent=i, rows=rows, rejected=dict(rejected),
                published=sent, published_bytes=sent_bytes, peak_rss_mib=peak_rss_mib(),
                cpu_s=cpu_s)))
            rejected, sent, sent_bytes, cpu_s = Counter(), 0, 0, 0.0

    async def _read_states(self, sub: Subscription) -> None:
        await self._info_ready.wait()
        assert self.info is not None
        n = self.info.n_agents
        async for d in sub:
            msg = self._decode(d.payload, d.key)
            if not isinstance(msg, AgentState):
                if msg is not None:
                    self.stats.rejected["wrong_kind"] += 1
                continue
            if self.keys.agent_of(d.key) != msg.agent or msg.agent >= n:
                self.stats.rejected["wrong_key"] += 1
                continue
            self._arrive(msg)

    def _arrive(self, msg: AgentState) -> None:
        """A state from decoy ``msg.agent`` reaches the decoys this process hosts."""
        delivered = False
        for i in self.ids:
            if i == msg.agent:
                continue
            box = self._inbox(i, msg.episode)
            if msg.tick > box.tick + 2:  # no decoy is more than a tick ahead
                self.stats.rejected["future_tick"] += 1
                continue
            delivered |= box.arrive(msg)
        if delivered:
            self._changed.notify()

    def _share(self, state: AgentState) -> None:
        """Send a hosted decoy's state to the others: over the network to other processes,
        directly to the decoys hosted here (the same links and faults apply to both)."""
        self.t.publish(self.keys.state(state.agent), encode(state), remote_only=True)
        if len(self.ids) > 1:
            self._arrive(state)

    async def _watch_world(self, sub: Subscription) -> None:
        seen = False
        async for d in sub:
            if d.alive:
                seen = True
            elif seen and not self._done.is_set():
                raise WorldGone("the world process left the run before it ended")

    async def _watch_peers(self, alive: Subscription) -> None:
        """Keep the set of decoys present (their ``alive`` tokens) up to date."""
        async for d in alive:
            idx = self.keys.agent_of(d.key)
            if idx is None:
                continue
            if d.alive:
                self._present.add(idx)
            else:
                self._present.discard(idx)
                log.warning("decoy %d left the run", idx)
            self._changed.notify()

    async def _get_ready(self) -> None:
        await self._info_ready.wait()
        assert self.info is not None
        everyone = set(range(self.info.n_agents))
        await self._changed.wait_for(lambda: everyone <= self._present)
        self._tokens += [self.t.declare_token(self.keys.ready_agent(i)) for i in self.ids]
        log.info("decoys %s ready", self.ids)

    def _team_state(self, obs: Observation, box: Inbox) -> dyn.WorldState:
        """The team state as decoy ``obs.agent`` knows it: its own from the world, the
        others' as last heard (or dead-reckoned) from the others."""
        assert self._initial is not None
        init = self._initial
        ft, att = init.ft.copy(), init.attacker.copy()
        heading, gamma, los = init.ft_heading.copy(), init.gamma.copy(), init.los.copy()
        for j in range(box.n):
            est = box.estimate(j, obs.tick) if j != obs.agent else None
            if est is not None:
                ft[0, j], heading[0, j], att[0, j], gamma[0, j], los[0, j] = est
        i = obs.agent
        ft[0, i], att[0, i] = obs.ft, obs.attacker
        heading[0, i], gamma[0, i], los[0, i] = obs.heading, obs.gamma, obs.los
        return dyn.WorldState(
            tick=obs.tick, ship=obs.ship[None].copy(), honeypot=obs.honeypot[None].copy(),
            ft=ft, ft_heading=heading, attacker=att, gamma=gamma, los=los,
        )

    async def _wait_peers(self, box: Inbox, tick: int) -> int:
        """Wait for the messages the links deliver at ``tick``; return how many are missing."""
        assert self.info is not None
        # Wait only for decoys that are present: a dead one is not waited for.
        expected = {e for e in box.expected(tick) if e[0] in self._present}
        if box.missing(tick, expected) == 0:
            return 0
        wait_s = self.info.peer_deadline_s
        if self.info.realtime and self.world is not None:
            # Real time: never wait past half a tick; a peer that skipped this tick will
            # not send, and the world does not wait.
            wait_s = min(wait_s, 0.5 * self.world.dt_s / self.info.speed)
        try:
            async with asyncio.timeout(wait_s):
                await self._changed.wait_for(lambda: box.missing(tick, expected) == 0)
        except TimeoutError:
            pass
        return box.missing(tick, expected)

    async def _play(self, i: int) -> None:
        await self._info_ready.wait()
        assert self.world is not None and self.learner is not None and self.info is not None
        w, lp = self.world, self.learner
        me = np.array([i], dtype=np.int64)
        episode = -1
        memory: decoy.DecoyMemory | None = None
        uniforms = np.zeros(0)
        noise = np.zeros(0)
        queue = self._obs[i]
        predicted: AgentState | None = None
        last_tick = -1
        realtime = self.info.realtime
        ideal = self.network.ideal
        while True:
            obs = await queue.get()
            if realtime:  # act on the freshest observation; skip those overtaken
                while (newer := _newest(queue)) is not None:
                    self.stats.skipped_obs += 1
                    obs = newer
            fresh = episode == -1  # a decoy (re)joining takes the run where it is
            in_order = obs.episode == episode and (
                obs.tick == last_tick + 1 or (realtime and obs.tick > last_tick))
            next_episode = obs.episode > episode and (obs.tick == 0 or realtime)
            if not (fresh or in_order or next_episode):
                self.stats.rejected["unexpected_tick"] += 1  # a repeat, or a forgery
                continue
            gap = obs.episode == episode and obs.tick != last_tick + 1
            last_tick = obs.tick
            if obs.episode != episode:
                predicted = None
                episode = obs.episode
                draws = agent_draws(run_seeds(self.info.seed + episode, self.info.n_agents)
                                    .agents[i], w.n_headings, w.max_ticks)
                uniforms, noise = draws.uniforms, draws.initial_noise
                memory = None
                self.stats.episodes += 1
            box = self._inbox(i, obs.episode)
            box.advance(obs.tick)
            sensed = AgentState(
                episode=obs.episode, tick=obs.tick, agent=i, ft=obs.ft, heading=obs.heading,
                attacker=obs.attacker, gamma=obs.gamma, los=obs.los,
                relayed=self._relayed(box, obs.tick),
            )
            box.own = sensed
            if predicted is None or not _same_state(predicted, sensed):
                self._share(sensed)
            # Just (re)joined: what the others sent before now never reached this decoy.
            waits = self.info.n_agents > 1 and not fresh
            missing = await self._wait_peers(box, obs.tick) if waits else 0
            self.stats.stale_peer_ticks += missing > 0
            state = self._team_state(obs, box)
            reward = max_regret = None
            fallback = False
            if obs.tick == 0:
                memory = decoy.start(lp, w, state, me, noise[None, None, :])
            elif memory is None:
                memory = self._rejoin(i, obs, state, me) or decoy.start(
                    lp, w, state, me, noise[None, None, :])
            elif gap:  # ticks were skipped: keep the regrets, look ahead from here
                memory = decoy.resume(lp, w, state, me, memory.regret, memory.count, memory.t)
            else:
                played = state.ft_heading[:, me]
                memory, info = decoy.learn(lp, w, memory, played, state)
                reward = float(info.reward[0, 0])
                max_regret = float(info.max_regret[0, 0])
                fallback = bool(info.fallback[0, 0])
                if self.checkpoint_dir is not None and obs.tick % self.info.checkpoint_every == 0:
                    self._save(i, obs, memory)
            u = uniforms[min(obs.tick, uniforms.size - 1)]
            heading = int(decoy.choose(memory, np.array([[u]]))[0, 0])
            self.t.publish(self.keys.action(i), encode(Action(
                episode=obs.episode, tick=obs.tick, agent=i, heading=heading, reward=reward,
                max_regret=max_regret, fallback=fallback, stale_peers=missing,
                ages=box.ages(obs.tick) if not ideal else (),
                link_events=box.take_events(),
            )))
            # Share the next state now: the FT moves as this decoy steers it and its attacker
            # answers by PN, exactly as the look-ahead computed (bit for bit). The other
            # decoys then have it while the world steps, one network hop sooner; should the
            # world not apply this heading, the sensed state is sent when it differs.
            predicted = _predicted_state(memory, obs, heading, self._relayed(box, obs.tick))
            self._share(predicted)
            if obs.tick % 64 == 0:
                box.forget(obs.tick - 64)
                for key in [k for k in self._inboxes if k[0] == i and k[1] < obs.episode]:
                    del self._inboxes[key]

    def _checkpoint_path(self, i: int) -> Path:
        assert self.checkpoint_dir is not None
        return self.checkpoint_dir / f"decoy-{i}.npz"

    def _save(self, i: int, obs: Observation, memory: decoy.DecoyMemory) -> None:
        """Save decoy i's learner state (atomically: a crash never leaves half a file)."""
        path = self._checkpoint_path(i)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp.npz")
        np.savez(tmp, run=self.keys.run, episode=obs.episode, tick=obs.tick, t=memory.t,
                 regret=memory.regret, count=memory.count)
        os.replace(tmp, path)

    def _rejoin(self, i: int, obs: Observation, state: dyn.WorldState,
                me: np.ndarray) -> decoy.DecoyMemory | None:
        """Resume decoy i from its last checkpoint of this episode, if asked and found."""
        assert self.info is not None and self.world is not None and self.learner is not None
        if self.checkpoint_dir is None or self.info.rejoin != "checkpoint":
            return None
        path = self._checkpoint_path(i)
        try:
            with np.load(path) as saved:
                if str(saved["run"]) != self.keys.run or int(saved["episode"]) != obs.episode:
                    return None  # another run's, or another episode's
                log.warning("decoy %d rejoins at tick %d from its checkpoint of tick %d", i,
                            obs.tick, int(saved["tick"]))
                self.stats.resumed += 1
                return decoy.resume(self.learner, self.world, state, me, saved["regret"],
                                    saved["count"], int(saved["t"]))
        except (OSError, KeyError, ValueError):
            return None

    def _relayed(self, box: Inbox, tick: int) -> tuple[PeerState, ...]:
        if not self.network.relay:
            return ()
        out = []
        for j in range(box.n):
            heard = box.latest(j, tick) if j != box.me else None
            if heard is not None:
                out.append(PeerState(tick=heard.tick, agent=j, ft=heard.ft,
                                     heading=heard.heading, attacker=heard.attacker,
                                     gamma=heard.gamma, los=heard.los))
        return tuple(out)


def _predicted_state(memory: decoy.DecoyMemory, obs: Observation, heading: int,
                     relayed: tuple[PeerState, ...]) -> AgentState:
    """This decoy's state one tick after ``obs`` if the world applies ``heading``."""
    look = memory.lookahead
    return AgentState(
        episode=obs.episode, tick=obs.tick + 1, agent=obs.agent, ft=look.ft[0, 0, heading],
        heading=heading, attacker=look.attacker[0, 0, heading],
        gamma=float(look.gamma[0, 0, heading]), los=float(look.los[0, 0, heading]),
        relayed=relayed,
    )


def _same_state(a: AgentState, b: AgentState) -> bool:
    return (a.episode, a.tick, a.heading, a.gamma, a.los) == (
        b.episode, b.tick, b.heading, b.gamma, b.los
    ) and bool(np.array_equal(a.ft, b.ft) and np.array_equal(a.attacker, b.attacker))


def _newest(queue: asyncio.Queue[Observation]) -> Observation | None:
    """The newest observation waiting in ``queue`` (the others are dropped), or None."""
    newest = None
    while not queue.empty():
        newest = queue.get_nowait()
    return newest
