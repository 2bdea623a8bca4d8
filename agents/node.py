"""The agent process: a thin asyncio shell around any :class:`~agents.protocol.Agent`.

A process hosts one agent or several (as asyncio tasks sharing one session). Each agent
hears from the world only what it senses, shares with its peers what its
:meth:`~agents.protocol.Agent.share` says, waits for theirs (up to a deadline), acts, and
sends its action to the world. The process never looks inside a payload beyond checking
it against the scenario's schema; topologies, faults, relaying, checkpoints and rejoins
are the same for every scenario.

Handshake: subscribe, declare ``alive/agent/<i>``; on the world's ``Info`` (which it sends
to every agent that appears) learn the run's configuration, make the agents and subscribe
to what their peers send (in a static topology, only the senders of their incoming
links); once every other agent's ``alive`` token is seen, declare ``ready/agent/<i>``.

Each agent publishes one message per tick, its action, which carries its share for the
next tick (:attr:`~comms.messages.Action.forecast`): the world and the peers subscribe to
it. A share of its own (``agent/<i>/state``) is sent only when what it senses differs
from what it forecast. The peers' messages wait in their subscription until a hosted
agent's tick needs them: they do not wake the process one by one.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections import Counter
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.board import Board, BoardInbox
from agents.checkpoints import Checkpoints
from agents.errors import BadAssignment, WorldGone, WrongRun
from agents.inbox import Expected, Inbox
from agents.protocol import Agent, Call, Decision, act_together
from agents.seeding import RunSeeds, run_seeds
from comms.blame import Blame
from comms.codec import decode_delivery, encode
from comms.errors import (
    MalformedMessage,
    count_malformed,
    tell_again,
)
from comms.keys import Keys
from comms.links import UnreliableLinks
from comms.messages import (
    Action,
    EpisodeEnd,
    Info,
    LinkReport,
    Message,
    Observation,
    Progress,
    Relayed,
    Resend,
    Share,
    Shutdown,
    Start,
)
from comms.params import NetworkParams
from comms.payload import Payload, Schema, check, same
from comms.topology import Adjacency, adjacency
from comms.transport import (
    WAKE,
    Delivery,
    Subscription,
    Token,
    Transport,
    peak_rss_mib,
    process_cpu_s,
    rss_mib,
)

log = logging.getLogger(__name__)

#: Makes agent ``i`` of the run that ``Info`` describes (the scenario's plug-in).
AgentMaker = Callable[[Info, int], Agent]
#: What a hosted agent hears through: an inbox of its own, or its view of the board its
#: process keeps for all of them (the ideal network, see :mod:`agents.board`).
Hearing = Inbox | BoardInbox


def forecast_share(action: Action) -> Share | None:
    """The share for ``tick + 1`` that ``action`` carries, if any (its forecast)."""
    if action.forecast is None:
        return None
    return Share(
        schema_name=action.schema_name, schema_version=action.schema_version,
        episode=action.episode, agent=action.agent, tick=action.tick + 1,
        data=action.forecast, relayed=action.relayed, said_ahead=True)


#: How often an agent process that waits for its world or its peers says what it waits for.
WAIT_REMINDER_S = 5.0


@dataclass
class AgentStats:
    """Counters of one process, reported at exit."""

    rejected: Counter[str] = field(default_factory=Counter)
    stale_peer_ticks: int = 0
    episodes: int = 0
    acts_together: Counter[int] = field(default_factory=Counter)  # calls by agents acting


@dataclass
class _Hosted:
    """One agent this process hosts, and where it is in the run."""

    id: int
    agent: Agent
    episode: int = -1
    last_tick: int = -1
    forecast: tuple[int, Payload] | None = None  # (tick, share) said ahead
    # What it sent, to send again when the world asks (lock-step): its shares of the
    # last ticks (and whether each was said ahead), and its last action.
    said: dict[int, tuple[Payload, tuple[Relayed, ...], bool]] = field(default_factory=dict)
    acted: tuple[int, bytes] | None = None
    joined: bool = True  # its next action is the first of this process
    checkpoint_tick: int = -1  # the tick of the checkpoint it resumed from, until it acts
    tag: dict[str, Any] = field(default_factory=dict)  # what its messages of this episode carry
    state_key: str = ""  # where it publishes its shares, and its actions
    action_key: str = ""


class AgentProcess:
    """Hosts the agents ``ids`` of run ``run`` on ``transport``.

    Args:
        transport: the network.
        run: the run id.
        ids: the agents to host.
        make_agent: builds an agent from the run's configuration.
        checkpoint_dir: where each agent's learning state is saved, and resumed from on a
            rejoin (None: no checkpoints).

    Attributes:
        set_up: set once the run's configuration came and the hosted agents are made.
        warm: set once every hosted agent has acted once: what the set-up and the first
            tick made (the agents, and whatever they compile or load as they start) lives
            as long as the run.
    """

    def __init__(self, transport: Transport, run: str, ids: Sequence[int],
                 make_agent: AgentMaker, checkpoint_dir: Path | None = None) -> None:
        if not ids:
            raise BadAssignment("an agent process needs at least one agent id")
        self.t = transport
        self.keys = Keys(run)
        self.ids = sorted(set(ids))
        self.make_agent = make_agent
        self.stats = AgentStats()
        self.checkpoints = None if checkpoint_dir is None else Checkpoints(checkpoint_dir, run)
        self.info: Info | None = None
        self.schema: Schema | None = None
        self.network = NetworkParams()
        self._hosted: dict[int, _Hosted] = {}
        self._adjacency: tuple[Adjacency, dict[tuple[int, int], dict[str, object]]] | None = None
        self._inboxes: dict[tuple[int, int], Inbox] = {}
        self._receiving: dict[tuple[int, int], list[Inbox]] = {}  # see _boxes_of
        self._links: dict[int, UnreliableLinks] = {}  # by episode
        self._boards: dict[int, Board] | None = None  # by episode, where they serve
        self._receivers_of: dict[int, list[int]] = {}  # by sender (see _receivers)
        self._episode_seeds: tuple[int, RunSeeds] | None = None
        self._changed = asyncio.Condition()
        # The agents waiting for their peers' shares (each its test and its wake-up), and
        # the task that takes the peers' messages in for them (see _wait_for_shares).
        self._share_waits: list[tuple[Callable[[], bool], asyncio.Future[None]]] = []
        self._pump: asyncio.Task[None] | None = None
        self._held: asyncio.Queue[tuple[Share, int]] = asyncio.Queue()
        self._reported: Counter[str] = Counter()
        self._sent = (0, 0, 0)  # published, their bytes, peer messages received
        self._cpu_mark = process_cpu_s()
        self._present: set[int] = set()
        self.set_up = asyncio.Event()
        self.warm = asyncio.Event()
        self._acted: set[int] = set()  # hosted agents that have acted, until all have
        self._acting: list[tuple[Agent, Call, asyncio.Future[Decision]]] = []
        self._between: set[int] = set()  # hosted agents waiting for their next observation
        self._obs: dict[int, Subscription] = {}  # each hosted agent's observations
        self._done = asyncio.Event()
        self._tokens: list[Token] = []
        self._peers: Subscription | None = None
        self._ready = False
        self._told: Counter[Hashable] = Counter()  # payloads refused and logged, by sender
        self._in: dict[str, Blame] = {}  # the agents' calls, blamed on the scenario

    def _decode(self, d: Delivery) -> Message | None:
        try:
            return decode_delivery(d)
        except MalformedMessage as exc:
            count_malformed(self.stats.rejected, exc, log)
            return None

    async def serve(self) -> AgentStats:
        """Join the run, play every episode, leave on the world's shutdown."""
        # Only this process's own observations: never every agent's.
        world_subs = [self.t.subscribe(self.keys.info), self.t.subscribe(self.keys.control)]
        self._obs = {i: self.t.subscribe(self.keys.obs(i)) for i in self.ids}
        present = set(await self.t.present_tokens(self.keys.alive_agents))
        taken = [i for i in self.ids if self.keys.alive_agent(i) in present]
        if taken:
            raise BadAssignment(f"agents {taken} already run in run {self.keys.run} "
                                f"(another process holds their tokens): give each process "
                                f"its own --id")
        worlds = self.t.watch_tokens(Keys.any_world())
        world_token = self.t.watch_tokens(self.keys.alive_world)
        alive = self.t.watch_tokens(self.keys.alive_agents)
        self._tokens = [self.t.declare_token(self.keys.alive_agent(i)) for i in self.ids]
        try:
            async with asyncio.TaskGroup() as tg:
                tasks = [
                    *(tg.create_task(self._read_world(sub), name=f"agent-world-reader-{k}")
                      for k, sub in enumerate(world_subs)),
                    tg.create_task(self._release_held(), name="agent-held-states"),
                    tg.create_task(self._watch_world(world_token), name="agent-world-watch"),
                    tg.create_task(self._watch_peers(alive), name="agent-peers"),
                    tg.create_task(self._get_ready(), name="agent-ready"),
                    tg.create_task(self._say_what_it_waits_for(worlds), name="agent-waits"),
                ]
                agents = [tg.create_task(self._play(i), name=f"agent-{i}") for i in self.ids]
                await self._done.wait()
                for task in [*tasks, *agents]:
                    task.cancel()
        finally:
            for token in self._tokens:  # leave the run: the world waits for this
                token.close()
            if self.checkpoints is not None:
                self.checkpoints.close()
        return self.stats

    async def _read_world(self, sub: Subscription) -> None:
        async for d in sub:
            msg = self._decode(d)
            if isinstance(msg, Info):
                self._set_info(msg)
            elif isinstance(msg, Observation):
                self.stats.rejected["wrong_key"] += 1  # an observation's key is obs/<i>
            elif isinstance(msg, Shutdown):
                log.info("world shut the run down (complete=%s)", msg.complete)
                self._done.set()
            elif isinstance(msg, EpisodeEnd):
                self._report_links(msg.episode)
            elif isinstance(msg, Resend):
                self._answer(msg)
            elif isinstance(msg, Start):
                self._cpu_mark = process_cpu_s()
                log.debug("%s", msg)
            elif isinstance(msg, Progress):
                pass  # for the launcher and watchers
            elif msg is not None:
                self.stats.rejected["wrong_kind"] += 1

    def _answer(self, msg: Resend) -> None:
        """Send again what the hosted agents sent for the tick the world asks about: each
        one's share (for its peers) and, for those whose action is overdue, the action."""
        schema = self.schema
        for me in self._hosted.values():
            if me.episode != msg.episode or schema is None:
                continue
            said = me.said.get(msg.tick)
            if said is not None:
                self.t.publish(self.keys.state(me.id), encode(Share(
                    schema_name=schema.name, schema_version=schema.version,
                    episode=me.episode, agent=me.id, tick=msg.tick, data=said[0],
                    relayed=said[1], said_ahead=said[2])), remote_only=True)
            if me.id in msg.agents and me.acted is not None and me.acted[0] == msg.tick:
                self.t.publish(self.keys.action(me.id), me.acted[1], remote_only=True)

    def _refusal(self, msg: Observation | Share, key: str) -> str | None:
        """Why an observation or a share is refused, or None."""
        observation, src = type(msg) is Observation, msg.agent
        if self.keys.agent_of(key) != src or (observation and src not in self._obs):
            return "wrong_key"
        schema, info = self.schema, self.info
        if schema is None or info is None:
            return "early"
        if src >= info.n_agents:
            return "wrong_key"
        if msg.schema_name != schema.name or msg.schema_version != schema.version:
            return "wrong_schema"
        fields = schema.obs if observation else schema.share
        why = check(msg.data, fields)
        if why is None and isinstance(msg, Share) and msg.relayed:
            why = next((w for r in msg.relayed if (w := check(r.data, fields))), None)
        if why is not None:
            self._tell(msg, f"{msg.kind} {why}")
            return "bad_payload"
        return None

    def _tell(self, msg: Observation | Share, why: str) -> None:
        """Say why a payload was refused, the first times per sender."""
        end = tell_again(self._told, msg.agent)
        if end is not None:
            sender = "the world" if isinstance(msg, Observation) else f"agent {msg.agent}"
            log.warning("refused a message of %s (bad_payload), episode %d tick %d: %s%s",
                        sender, msg.episode, msg.tick, why, end)

    def _set_info(self, msg: Info) -> None:
        if self.info is not None:
            return
        bad = [i for i in self.ids if i >= msg.n_agents]
        if bad:
            raise BadAssignment(f"agents {bad} requested, but the run has {msg.n_agents} "
                                f"(ids 0..{msg.n_agents - 1})")
        self.network = NetworkParams.model_validate(msg.network)
        if not self.network.ideal:
            self._adjacency = adjacency(self.network.topology, msg.n_agents, msg.seed)
        self._hosted = {i: _Hosted(i, self.make_agent(msg, i), state_key=self.keys.state(i),
                                   action_key=self.keys.action(i)) for i in self.ids}
        self.schema = self._hosted[self.ids[0]].agent.schema
        self._in = {name: Blame(msg.scenario, f"Agent.{name}")
                    for name in ("start", "share", "act", "save", "load")}
        self.info = msg
        keys = self._peer_keys(msg.n_agents)
        # Lock-step takes a tick's shares at the tick: on every agent's keys they wait in
        # the transport until then (pulled); in real time, or on the keys of a few senders
        # (a subscription each), they are handed over as they come.
        pulled = not msg.realtime and keys == [self.keys.states, self.keys.actions]
        self._peers = self.t.subscribe(*keys, pulled=pulled)
        if self._adjacency is None and not self.network.relay and len(self.ids) > 1:
            self._boards = {}  # the hosted agents hear the same: see agents.board
        for i in self.ids:  # declared before the first tick, which would wait for them
            self.t.advertise(self.keys.state(i), remote_only=True)
            self.t.advertise(self.keys.action(i), remote_only=True)
        self.set_up.set()

    def _peer_keys(self, n: int) -> list[str]:
        """The keys on which the hosted agents' peers send: in a static topology only those
        of the senders of their incoming links, else (and when that is everyone) all."""
        others = [j for j in range(n) if j not in self.ids]
        if self._adjacency is not None:
            adj = self._adjacency[0]
            senders = [j for j in others if any(adj[j, i] for i in self.ids)]
            if len(senders) < len(others) and self.network.topology.name != "range":
                return [key for j in senders
                        for key in (self.keys.state(j), self.keys.action(j))]
        return [self.keys.states, self.keys.actions]

    def _inbox(self, i: int, episode: int) -> Hearing:
        """What agent ``i`` hears through in ``episode``."""
        if self._boards is not None:
            return self._board(episode).views[i]
        return self._own_inbox(i, episode)

    def _board(self, episode: int) -> Board:
        """The board of ``episode`` (those of the episodes before the last dropped)."""
        assert self._boards is not None
        board = self._boards.get(episode)
        if board is None:
            board = Board(self._run_info().n_agents, self.ids)
            self._boards = {e: b for e, b in self._boards.items() if e >= episode - 1}
            self._boards[episode] = board
        return board

    def _own_inbox(self, i: int, episode: int) -> Inbox:
        """Agent ``i``'s inbox of its own in ``episode``."""
        box = self._inboxes.get((i, episode))
        if box is None:
            info = self._run_info()
            impairment = None if self._adjacency is None else self._links_of(episode)
            box = Inbox(me=i, n=info.n_agents, network=self.network, impairment=impairment,
                        hold=self._hold if info.realtime else None,
                        position_field=info.position_field)
            self._inboxes[(i, episode)] = box
        return box

    def _links_of(self, episode: int) -> UnreliableLinks:
        """The run's links in ``episode``, shared by the inboxes of the agents hosted here
        (each verdict is a function of the link and the message alone)."""
        links = self._links.get(episode)
        if links is None:
            assert self._adjacency is not None
            seq = self._seeds(episode).links
            seed = int(seq.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))
            adj, settings = self._adjacency
            links = UnreliableLinks(self.network.faults, adj, settings, seed,
                                    self._run_info().dt_s)
            self._links = {e: k for e, k in self._links.items() if e >= episode - 1}
            self._links[episode] = links
        return links

    def _seeds(self, episode: int) -> RunSeeds:
        """The seed sequences of ``episode`` (spawned once per episode in this process: one
        per agent of the run)."""
        if self._episode_seeds is None or self._episode_seeds[0] != episode:
            info = self._run_info()
            self._episode_seeds = episode, run_seeds(info.seed + episode, info.n_agents)
        return self._episode_seeds[1]

    def _run_info(self) -> Info:
        if self.info is None:
            raise RuntimeError("the run's configuration has not arrived")
        return self.info

    def _hold(self, delay_ms: float, msg: Share, delay_ticks: int) -> None:
        """Real time: deliver ``msg`` to its inboxes ``delay_ms`` from now."""
        loop = asyncio.get_running_loop()
        loop.call_later(delay_ms / 1000.0, self._held.put_nowait, (msg, delay_ticks))

    async def _release_held(self) -> None:
        while True:
            msg, delay_ticks = await self._held.get()
            delivered = False
            for i in self.ids:
                box = self._inboxes.get((i, msg.episode))
                if box is not None and i != msg.agent:
                    delivered |= box.route(msg, delay_ticks)
            if delivered:
                self._wake_waiters()

    def _wake_waiters(self) -> None:
        """A share reached an inbox without the network (handed over in this process, or
        held back by the links in real time): the agents waiting for shares look again."""
        if self._share_waits and self._peers is not None:
            self._peers.wake()

    async def _wait_for_shares(self, done: Callable[[], bool]) -> None:
        """Return once ``done()`` holds, looked at as the peers' messages come in. One task
        takes them in for all the agents waiting (:meth:`_pump_shares`), and wakes each
        once its shares are in: where each took them in itself, every message woke every
        one (at a swarm's first tick, 64 decoys of one process each woken for each of
        hundreds of shares)."""
        if done():
            return
        waiting = (done, asyncio.get_running_loop().create_future())
        self._share_waits.append(waiting)
        if self._pump is None or self._pump.done():
            self._pump = asyncio.create_task(self._pump_shares(), name="agent-shares")
        try:
            await waiting[1]
        finally:
            if waiting in self._share_waits:  # given up (the deadline): not woken
                self._share_waits.remove(waiting)
                if not self._share_waits and self._peers is not None:
                    self._peers.wake()  # the pump stops

    async def _pump_shares(self) -> None:
        """Take the peers' messages in while agents wait for them, and wake those whose
        shares are in (an error is theirs: each waiting agent's task fails with it)."""
        assert self._peers is not None
        try:
            while self._share_waits:
                await self._peers.wait()
                self._take_peers()
                for done, woken in self._share_waits:
                    if not woken.done() and done():  # (done: given up, being removed)
                        woken.set_result(None)
                self._share_waits = [w for w in self._share_waits if not w[1].done()]
        except Exception as exc:
            for _, woken in self._share_waits:
                if not woken.done():
                    woken.set_exception(exc)
            self._share_waits = []

    async def _notify(self) -> None:
        async with self._changed:
            self._changed.notify_all()

    async def _wait_until(self, predicate: Callable[[], bool]) -> None:
        """Return once ``predicate()`` holds; it is looked at again at each notification."""
        async with self._changed:
            await self._changed.wait_for(predicate)

    def _report_links(self, episode: int) -> None:
        """At an episode's end: each agent's link counts, and what this process refused."""
        self._take_peers()  # what came since the last tick counts
        rejected = self.stats.rejected - self._reported
        self._reported = self.stats.rejected.copy()
        received = self._peers.received if self._peers is not None else 0
        sent, sent_bytes, heard = (self.t.published - self._sent[0],
                                   self.t.published_bytes - self._sent[1],
                                   received - self._sent[2])
        self._sent = (self.t.published, self.t.published_bytes, received)
        cpu, rss = process_cpu_s(), rss_mib()
        cpu_s, self._cpu_mark = cpu - self._cpu_mark, cpu
        self._receiving = {k: v for k, v in self._receiving.items() if k[1] != episode}
        board = None if self._boards is None else self._boards.get(episode)
        for i in self.ids:
            box = self._inboxes.pop((i, episode), None)
            counts = (board.views[i].counts if board is not None
                      else {} if box is None else box.counts)
            rows = tuple(c.row(src) for src, c in sorted(counts.items()))
            self.t.publish(self.keys.link_report(i), encode(LinkReport(
                episode=episode, agent=i, rows=rows, rejected=dict(rejected),
                published=sent, published_bytes=sent_bytes, received=heard,
                peak_rss_mib=peak_rss_mib(), rss_mib=rss, cpu_s=cpu_s)))
            rejected, sent, sent_bytes, heard, cpu_s, rss = Counter(), 0, 0, 0, 0.0, 0.0

    def _take_peers(self) -> None:
        """Take in every message of the peers waiting in the subscription. They wait there
        until an agent's tick (or its wait for them) needs them: a tick's shares cost the
        process one wake-up, not one each; in real time the links' latencies run from each
        one's receipt all the same."""
        if self._peers is not None:
            for d in self._peers.take():
                if d is not WAKE:
                    self._from_peer(d)

    def _from_peer(self, d: Delivery) -> None:
        """One message of a peer: its share (an action carries its forecast) to the
        inboxes, or counted and dropped."""
        msg = self._decode(d)
        if isinstance(msg, Action):
            msg = forecast_share(msg)
            if msg is None:
                return
        elif not isinstance(msg, Share):
            if msg is not None:
                self.stats.rejected["wrong_kind"] += 1
            return
        reason = self._refusal(msg, d.key)
        if reason is not None:
            self.stats.rejected[reason] += 1
        else:
            self._arrive(msg, 1e3 * (time.monotonic() - d.at))

    def _arrive(self, msg: Share, waited_ms: float = 0.0) -> bool:
        """A share from agent ``msg.agent``, received ``waited_ms`` ago, reaches the agents
        this process hosts; whether any of them got it now."""
        if self._boards is not None:
            board = self._board(msg.episode)
            if board.ahead_of_all(msg.tick):  # no agent is more than a tick ahead
                self.stats.rejected["future_tick"] += len(self._receivers(msg.agent))
                return False
            return board.arrive(msg)
        delivered = False
        for box in self._boxes_of(msg.agent, msg.episode):
            if msg.tick > box.tick + 2:  # no agent is more than a tick ahead
                self.stats.rejected["future_tick"] += 1
                continue
            delivered |= box.arrive(msg, waited_ms)
        return delivered

    def _boxes_of(self, src: int, episode: int) -> list[Inbox]:
        """The inboxes in ``episode`` of the agents hosted here that hear ``src`` (listed
        once per sender and episode: every share of a tick goes to each)."""
        boxes = self._receiving.get((src, episode))
        if boxes is None:
            boxes = [self._own_inbox(i, episode) for i in self._receivers(src)]
            self._receiving[(src, episode)] = boxes
        return boxes

    def _receivers(self, src: int) -> list[int]:
        """The agents hosted here at the end of a link from ``src`` (every one but ``src``
        itself in the ideal network)."""
        out = self._receivers_of.get(src)
        if out is None:
            adj = None if self._adjacency is None else self._adjacency[0]
            out = [i for i in self.ids if i != src and (adj is None or bool(adj[src, i]))]
            self._receivers_of[src] = out
        return out

    def _share(self, me: _Hosted, tick: int, data: Payload,
               relayed: tuple[Relayed, ...]) -> None:
        """Send a hosted agent's share for ``tick`` to the others: over the network to
        other processes, directly to the agents hosted here (the same links and faults
        apply to both). A forecast travels with the action instead (:meth:`_send`)."""
        me.said[tick] = (data, relayed, False)
        self.t.publish(me.state_key, encode(Share(**me.tag, tick=tick, data=data,
                                                  relayed=relayed)), remote_only=True)
        self._share_here(me, tick, data, relayed, forecast=False)

    def _share_here(self, me: _Hosted, tick: int, data: Payload,
                    relayed: tuple[Relayed, ...], forecast: bool) -> None:
        """Hand a hosted agent's share for ``tick`` (said ahead: ``forecast``) to the
        other agents hosted here."""
        if self._receivers(me.id):
            share = Share(**me.tag, tick=tick, data=data, relayed=relayed,
                          said_ahead=forecast)
            if self._arrive(share):
                self._wake_waiters()

    async def _watch_world(self, sub: Subscription) -> None:
        seen = False
        async for d in sub:
            if d.alive:
                seen = True
            elif seen and not self._done.is_set():
                raise WorldGone("the world process left the run before it ended")

    async def _watch_peers(self, alive: Subscription) -> None:
        """Keep the set of agents present (their ``alive`` tokens) up to date."""
        async for d in alive:
            idx = self.keys.agent_of(d.key)
            if idx is None:
                continue
            if d.alive:
                self._present.add(idx)
            else:
                self._present.discard(idx)
                # At the run's end every agent leaves: only a leaving mid-run is news.
                (log.info if self._done.is_set() else log.warning)("agent %d left the run",
                                                                    idx)
            await self._notify()

    async def _get_ready(self) -> None:
        await self.set_up.wait()
        everyone = set(range(self._run_info().n_agents))
        await self._wait_until(lambda: everyone <= self._present)
        self._tokens += [self.t.declare_token(self.keys.ready_agent(i)) for i in self.ids]
        self._ready = True
        log.info("agents %s ready", self.ids)

    async def _say_what_it_waits_for(self, worlds: Subscription) -> None:
        """Until its agents are ready, say every few seconds what they wait for; stop at
        once if the only world in sight serves another run."""
        others: set[str] = set()
        while not self._ready:
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout(WAIT_REMINDER_S):
                    async for d in worlds:
                        run = Keys.run_of(d.key)
                        if run is not None and run != self.keys.run:
                            (others.add if d.alive else others.discard)(run)
            if self._ready:
                return
            if self.info is None and others:
                raise WrongRun(f"no world of run {self.keys.run!r} here; the world reached "
                               f"serves run(s) {sorted(others)}: give the agents that "
                               f"world's --run-id")
            if self.info is None:
                log.warning("agents %s of run %s wait for the world (nothing heard of it yet)",
                            self.ids, self.keys.run)
            else:
                missing = sorted(set(range(self.info.n_agents)) - self._present)
                log.warning("agents %s of run %s wait for agents %s to join", self.ids,
                            self.keys.run, missing)

    def _missing(self, box: Hearing, tick: int) -> tuple[int, Expected]:
        """How many of the shares the links deliver at ``tick`` are missing, of those
        expected (only from agents present: a dead one is not waited for)."""
        expected = box.expected(tick, self._present)
        return box.missing(tick, expected), expected

    async def _wait_peers(self, box: Hearing, tick: int, expected: Expected) -> int:
        """Wait for the ``expected`` shares the links deliver at ``tick``; return how many
        are missing."""
        info = self._run_info()
        wait_s = info.peer_deadline_s
        if info.realtime:
            # Real time: never wait past half a tick; a peer that skipped this tick will
            # not send, and the world does not wait.
            wait_s = min(wait_s, 0.5 * info.dt_s / info.speed)
        try:
            async with asyncio.timeout(wait_s):
                await self._wait_for_shares(lambda: box.missing(tick, expected) == 0)
        except TimeoutError:
            pass
        return box.missing(tick, expected)

    async def _play(self, i: int) -> None:
        """Agent ``i``'s ticks, one per observation it takes, read in this task (one wake-up
        a tick); what comes before the run's configuration is refused (``early``)."""
        sub = self._obs[i]
        while True:
            self._between.add(i)
            try:
                obs = self._observation(await sub.get())
            finally:
                self._between.discard(i)
            if obs is None:
                continue
            me = self._hosted[i]
            if self._run_info().realtime:  # the freshest: those overtaken are skipped
                while (d := sub.get_nowait()) is not None:
                    obs = self._observation(d) or obs
            obs = self._in_order(me, obs)
            if obs is not None:
                await self._tick(me, obs)

    def _observation(self, d: Delivery) -> Observation | None:
        """The observation ``d`` carries, or None (counted) for anything else."""
        if d is WAKE:
            return None
        msg = self._decode(d)
        if not isinstance(msg, Observation):
            if msg is not None:
                self.stats.rejected["wrong_kind"] += 1
            return None
        reason = self._refusal(msg, d.key)
        if reason is not None:
            self.stats.rejected[reason] += 1
            return None
        return msg

    def _in_order(self, me: _Hosted, obs: Observation) -> Observation | None:
        """``obs`` if it is the next to act on, or None for one out of order (a repeat, an
        old one, or a forgery). A later tick than the next is taken too, in lock-step as
        well: the world went on without this agent (the observation of a tick lost, and
        every copy of it), and an agent that waited for it would never act again."""
        episode, tick = obs.episode, obs.tick
        if episode == me.episode and tick == me.last_tick:
            return None  # sent again by a world that waits for us: answered by _answer
        fresh = me.episode == -1  # an agent (re)joining takes the run where it is
        later = episode == me.episode and tick > me.last_tick
        if not (fresh or later or episode > me.episode):
            self.stats.rejected["unexpected_tick"] += 1
            return None
        return obs

    async def _tick(self, me: _Hosted, obs: Observation) -> None:
        """One tick of one agent: share, wait for the peers, act, send."""
        info = self._run_info()
        self._take_peers()  # lock-step: the shares that came since this agent's last tick
        fresh, tick = me.episode == -1, obs.tick
        if obs.episode != me.episode:
            self._begin_episode(me, obs)
        me.last_tick = tick
        for old in list(me.said):  # a tick or two
            if old < tick:
                del me.said[old]
        box = self._inbox(me.id, obs.episode)
        box.advance(tick)
        self._share_sensed(me, obs, box)
        # Just (re)joined mid-episode: what the others sent before now never reached this
        # agent. At an episode's first tick they all share after this agent subscribed.
        waits = info.n_agents > 1 and (not fresh or tick == 0)
        missing, expected = self._missing(box, tick) if waits else (0, {})
        if missing:
            missing = await self._wait_peers(box, tick, expected)
        self.stats.stale_peer_ticks += missing > 0
        call = Call(tick, obs.data, box.heard(tick))
        decision = (self._act(me, call) if len(self._hosted) == 1
                    else await self._act_together(me, call))
        self._send(me, obs, decision, box, missing)
        # Saved after the action is sent: a checkpoint never holds an act the world's
        # record lacks. Each agent every checkpoint_every ticks, those hosted here in turn
        # (64 checkpoints synced to disk at one tick took 50-80 ms).
        if self.checkpoints is not None and (tick + me.id) % info.checkpoint_every == 0:
            self._save(me, obs)
        if (tick + me.id) % 64 == 0:  # the agents hosted here in turn
            box.forget(tick - 64)

    def _act(self, me: _Hosted, call: Call) -> Decision:
        """``me``'s act, hosted alone here."""
        with self._in["act"]:
            return me.agent.act(*call)

    async def _act_together(self, me: _Hosted, call: Call) -> Decision:
        """``me``'s act, with several agents hosted here: those ready at the same moment
        act together (:func:`agents.protocol.act_together`), each as it would alone."""
        done: asyncio.Future[Decision] = asyncio.get_running_loop().create_future()
        self._acting.append((me.agent, call, done))
        if len(self._acting) == 1:
            asyncio.get_running_loop().call_soon(self._act_ready, 1)
        return await done

    def _act_ready(self, seen: int) -> None:
        """Act for the agents waiting, once a turn of the event loop brought no more and no
        hosted agent between ticks has an observation waiting: those come here within a
        few turns (one in the middle of its tick, waiting for its peers, is not waited
        for). The transport's thread is let hand over what it holds first: it needs the
        interpreter, which a tick holds (without, the 4 decoys of one process acted all
        together at 42 % of the paper's ticks, in 1.9 calls a tick; with, at 98 %)."""
        if len(self._acting) < len(self._hosted):
            time.sleep(0)
            if seen < len(self._acting) or self._observed_between_ticks():
                asyncio.get_running_loop().call_soon(self._act_ready, len(self._acting))
                return
        ready, self._acting = self._acting, []
        try:
            with self._in["act"]:
                decisions = act_together([a for a, _, _ in ready], [c for _, c, _ in ready])
        except Exception as exc:  # each waiting agent's task fails with it
            for _, _, done in ready:
                if not done.cancelled():
                    done.set_exception(exc)
            return
        self.stats.acts_together[len(ready)] += 1
        for (_, _, done), decision in zip(ready, decisions, strict=True):
            if not done.cancelled():
                done.set_result(decision)

    def _observed_between_ticks(self) -> bool:
        """Whether a hosted agent between two ticks has an observation waiting (it is woken
        for it)."""
        return any(self._obs[i].pending() for i in self._between)

    def _begin_episode(self, me: _Hosted, obs: Observation) -> None:
        """A new episode for ``me``: its randomness, and its checkpoint when it joins the
        episode late. Its inbox of the episode before stays until its links are reported:
        the world's end of that episode may be read after the next one's first
        observation (another subscription, another task)."""
        for key in [k for k in self._inboxes if k[0] == me.id and k[1] < obs.episode - 1]:
            del self._inboxes[key]
        self._receiving = {k: v for k, v in self._receiving.items() if k[1] >= obs.episode}
        me.episode, me.forecast, me.acted = obs.episode, None, None
        me.tag = {"schema_name": obs.schema_name, "schema_version": obs.schema_version,
                  "episode": obs.episode, "agent": me.id}
        me.said.clear()
        with self._in["start"]:
            me.agent.start(self._seeds(obs.episode).agents[me.id])
        self.stats.episodes += 1
        if obs.tick > 0:
            saved = self._load(me.id, obs.episode)
            if saved is not None:
                me.checkpoint_tick, state = saved
                with self._in["load"]:
                    me.agent.load(state)

    def _share_sensed(self, me: _Hosted, obs: Observation, box: Hearing) -> None:
        """Share what ``me`` senses at this tick, unless its forecast already said it."""
        tick = obs.tick
        with self._in["share"]:
            data = me.agent.share(tick, obs.data)
        box.own_position = data.get(box.position_field)
        told = me.forecast
        if told is None or told[0] != tick or not same(told[1], data):
            self._share(me, tick, data, box.relayable(tick))

    def _send(self, me: _Hosted, obs: Observation, decision: Decision, box: Hearing,
              missing: int) -> None:
        """The action to the world, with the forecast for the peers (they have it while the
        world steps); the agents hosted here get the forecast directly."""
        tick, forecast = obs.tick, decision.forecast
        relayed = box.relayable(tick) if forecast is not None else ()
        action = encode(Action(
            **me.tag, tick=tick, data=decision.action,
            report=decision.report, stale_peers=missing,
            heard=box.used(tick), joined=me.joined, checkpoint_tick=me.checkpoint_tick,
            link_events=box.take_events(tick), forecast=forecast, relayed=relayed))
        self.t.publish(me.action_key, action, remote_only=True)
        me.acted, me.forecast = (tick, action), None
        if not self.warm.is_set():
            self._acted.add(me.id)
            if len(self._acted) == len(self.ids):
                self.warm.set()
        me.joined, me.checkpoint_tick = False, -1
        if forecast is not None:
            me.forecast = (tick + 1, forecast)
            me.said[tick + 1] = (forecast, relayed, True)
            self._share_here(me, tick + 1, forecast, relayed, forecast=True)

    def _save(self, me: _Hosted, obs: Observation) -> None:
        """Save ``me``'s learning state of this tick (:class:`~agents.checkpoints.
        Checkpoints`: durably, off the event loop)."""
        assert self.checkpoints is not None
        with self._in["save"]:
            state = me.agent.save()
        if state:
            self.checkpoints.save(me.id, state, obs.episode, obs.tick)

    def _load(self, i: int, episode: int) -> tuple[int, Payload] | None:
        """Agent i's checkpoint of this run and episode, if asked for and found: its tick
        and the agent's state."""
        if self.checkpoints is None or self._run_info().rejoin != "checkpoint":
            return None
        try:
            saved = self.checkpoints.read(i)
        except (OSError, ValueError) as exc:
            self.stats.rejected["damaged_checkpoint"] += 1
            log.warning("agent %d rejoins fresh: its checkpoint (%s) cannot be read (%s)", i,
                        " or ".join(map(str, self.checkpoints.paths(i))), exc)
            return None
        if saved is None:
            return None
        run, saved_episode, tick, state = saved
        if run != self.keys.run or saved_episode != episode:
            return None  # another run's, or another episode's
        log.warning("agent %d rejoins from its checkpoint of tick %d", i, tick)
        return tick, state

