"""The world node with real decoy learners, over the in-memory transport and over Zenoh."""

from __future__ import annotations

import asyncio
import contextlib
import re
from collections.abc import Sequence
from contextlib import AsyncExitStack
from pathlib import Path

import msgpack
import numpy as np
import pandas as pd
import pytest

from agents.node import AgentProcess
from comms.codec import encode
from comms.keys import Keys
from comms.memory import MemoryHub, MemoryTransport
from comms.messages import LinkReport
from comms.payload import Payload
from comms.transport import Delivery
from experiments.config import ExperimentConfig
from experiments.processes import make_agent, world_node
from experiments.scenarios.honeypot.batch import run_inprocess
from tests.nodes import honeypot_action, run_nodes, zenoh_team
from world.errors import NotReady, TeamGone
from world.node import WorldNode

SHORT = {"world": {"max_time_s": 3.0}}


def _assert_same(a: object, b: object, fields: tuple[str, ...]) -> None:
    for name in fields:
        x, y = getattr(a, name), getattr(b, name)
        assert np.array_equal(x, y, equal_nan=True), name


FIELDS = ("ft", "attacker", "gamma", "heading", "ship", "honeypot", "miss", "gate", "reward",
          "max_avg_regret", "fallback", "end_tick")


@pytest.mark.parametrize("agents_first", [True, False])
async def test_lockstep_over_memory_equals_in_process(tmp_path: Path, run_id: str,
                                                      agents_first: bool) -> None:
    cfg = ExperimentConfig.model_validate({"seed": 11, **SHORT})
    hub = MemoryHub()
    report, trace = await run_nodes(cfg, run_id, MemoryTransport(hub),
                                    [MemoryTransport(hub) for _ in range(4)],
                                    [[0], [1], [2], [3]], tmp_path, agents_first)
    assert report.complete
    assert report.episodes[0].late_actions == 0
    _assert_same(trace, run_inprocess(cfg.world, cfg.learner, [11]), FIELDS)


async def test_adaptive_rho_over_the_runtime_equals_in_process(tmp_path: Path,
                                                               run_id: str) -> None:
    cfg = ExperimentConfig.model_validate({"seed": 4, **SHORT,
                                           "learner": {"rho_adaptive": True}})
    hub = MemoryHub()
    _, trace = await run_nodes(cfg, run_id, MemoryTransport(hub),
                               [MemoryTransport(hub) for _ in range(4)],
                               [[0], [1], [2], [3]], tmp_path)
    _assert_same(trace, run_inprocess(cfg.world, cfg.learner, [4]), FIELDS)


async def test_heterogeneous_decoys_over_the_runtime_equal_in_process(
        tmp_path: Path, run_id: str) -> None:
    """One slow decoy that turns less: the world moves its FT at its own speed, every decoy
    learns with it, and the runtime's trace equals the in-process run's."""
    cfg = ExperimentConfig.model_validate({"seed": 2, **SHORT, "world": {
        "max_time_s": 3.0, "speed_factors": [0.6, 1.0, 1.0, 1.0],
        "turn_limits_deg": [45.0, 90.0, 90.0, 90.0]}})
    hub = MemoryHub()
    _, trace = await run_nodes(cfg, run_id, MemoryTransport(hub),
                               [MemoryTransport(hub) for _ in range(4)],
                               [[0], [1], [2], [3]], tmp_path)
    ref = run_inprocess(cfg.world, cfg.learner, [2])
    _assert_same(trace, ref, FIELDS)
    step = np.hypot(*np.diff(ref.ft[:, 0], axis=0).transpose(2, 0, 1))  # (T, N) per tick
    v = cfg.world.dt_s * cfg.world.ship_speed_mps
    assert np.allclose(step[:, 0], 0.6 * v) and np.allclose(step[:, 1:], v)
    turns = np.remainder(np.diff(ref.heading[:, 0], axis=0), 36)
    assert np.minimum(turns, 36 - turns)[:, 0].max() <= 4  # 45° = 4 steps of 10°


async def test_several_decoys_per_process_and_episodes(tmp_path: Path, run_id: str) -> None:
    cfg = ExperimentConfig.model_validate({"seed": 5, "episodes": 2, **SHORT,
                                           "learner": {"rho": 0.95}})
    hub = MemoryHub()
    report, trace = await run_nodes(cfg, run_id, MemoryTransport(hub),
                                    [MemoryTransport(hub), MemoryTransport(hub)],
                                    [[0, 1, 2], [3]], tmp_path)
    assert [e.seed for e in report.episodes] == [5, 6]
    _assert_same(trace, run_inprocess(cfg.world, cfg.learner, [5, 6]), FIELDS)


class _SilentDecoy:
    """Joins the run like a decoy, then never acts."""

    def __init__(self, t: MemoryTransport, run: str, agent: int) -> None:
        keys = Keys(run)
        t.declare_token(keys.alive_agent(agent))
        t.declare_token(keys.ready_agent(agent))
        self.t = t


async def test_missed_deadline_keeps_heading_and_is_counted(tmp_path: Path, run_id: str) -> None:
    cfg = ExperimentConfig.model_validate({
        **SHORT, "runtime": {"action_deadline_s": 0.05, "peer_deadline_s": 0.005,
                             "leave_timeout_s": 0.05}})
    hub = MemoryHub()
    silent = _SilentDecoy(MemoryTransport(hub), run_id, 3)
    report, trace = await run_nodes(cfg, run_id, MemoryTransport(hub),
                                    [MemoryTransport(hub) for _ in range(3)],
                                    [[0], [1], [2]], tmp_path)
    del silent
    ep = report.episodes[0]
    assert ep.late_by_agent[3] == ep.ticks  # the silent one, every tick
    # The others act in time (50 ms) in most ticks, a loaded machine missing some.
    assert max(ep.late_by_agent[:3]) < ep.ticks / 2
    assert np.all(trace.heading[:, 0, 3] == 9)  # FT 3 keeps its initial heading North
    # Each tick the agents' turn lasted the deadline, waited out for the silent one
    # (timers may ring a little early): most of the episode.
    assert 0.9 * ep.ticks * 0.05 <= ep.agents_turn_s <= ep.wall_s
    assert not np.all(trace.heading[:, 0, 0] == 9)


async def test_late_and_forged_actions_are_counted_not_applied(tmp_path: Path,
                                                               run_id: str) -> None:
    cfg = ExperimentConfig.model_validate(SHORT)
    hub = MemoryHub()
    rogue = MemoryTransport(hub)
    keys = Keys(run_id)
    hub_world = MemoryTransport(hub)

    async def forge() -> None:
        for _ in range(200):
            rogue.publish(keys.action(1), encode(honeypot_action(0, 10_000, 1, 0)))
            rogue.publish(keys.action(1), encode(honeypot_action(0, 0, 2, 0)))
            rogue.publish(keys.action(1), encode(honeypot_action(0, 3, 1, 40)))
            rogue.publish(keys.action(1), b"\x00garbage")
            await asyncio.sleep(0.001)

    task = asyncio.ensure_future(forge())
    report, trace = await run_nodes(cfg, run_id, hub_world,
                                    [MemoryTransport(hub) for _ in range(4)],
                                    [[0], [1], [2], [3]], tmp_path)
    await task
    assert report.rejected["stale"] > 0
    assert report.rejected["wrong_key"] > 0
    assert report.rejected["msgpack"] + report.rejected["kind"] > 0
    # What was wrong is kept, field, value and rule: an author sees why.
    assert report.rejected_examples["bad_payload"] == (
        "agent 1, episode 0 tick 3: action heading = 40: not below 36 (its range is "
        "[low, high) = [0, 36))")
    assert "agent 2's action on" in report.rejected_examples["wrong_key"]
    assert report.as_dict()["rejected_examples"] == report.rejected_examples
    clean = run_inprocess(cfg.world, cfg.learner, [0])
    _assert_same(trace, clean, FIELDS)


async def test_realtime_world_steps_once_every_action_is_in(
        tmp_path: Path, run_id: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """In real time the world steps as soon as every decoy's action is in, not at the end
    of the tick's period (decoys on the in-memory transport answer within milliseconds)."""
    from experiments.scenarios.honeypot.world import HoneypotWorld
    from world.node import clock

    cfg = ExperimentConfig.model_validate({"world": {"max_time_s": 1.0},
                                           "runtime": {"realtime": True, "speed": 1.0}})
    began: list[float] = []
    stepped: list[float] = []
    observe, step = HoneypotWorld.observe, HoneypotWorld.step

    def observed(self: HoneypotWorld, agent: int) -> Payload:
        if agent == 0:
            began.append(clock())
        return observe(self, agent)

    def step_now(self: HoneypotWorld, actions: Sequence[Payload | None]) -> None:
        stepped.append(clock())
        step(self, actions)

    monkeypatch.setattr(HoneypotWorld, "observe", observed)
    monkeypatch.setattr(HoneypotWorld, "step", step_now)
    hub = MemoryHub()
    report, _ = await run_nodes(cfg, run_id, MemoryTransport(hub),
                                [MemoryTransport(hub) for _ in range(4)],
                                [[0], [1], [2], [3]], tmp_path)
    assert report.episodes[0].late_actions == 0
    period = cfg.world.dt_s
    waits = [s - b for b, s in zip(began, stepped, strict=False)]
    assert len(waits) == report.episodes[0].ticks - 1
    assert float(np.median(waits)) < period / 2  # waiting out the tick would be ~period


async def test_realtime_ticks_on_the_wall_clock(tmp_path: Path, run_id: str) -> None:
    cfg = ExperimentConfig.model_validate({
        **SHORT, "runtime": {"realtime": True, "speed": 2.0, "peer_deadline_s": 0.005}})
    hub = MemoryHub()
    loop = asyncio.get_running_loop()
    t0 = loop.time()
    report, _ = await run_nodes(cfg, run_id, MemoryTransport(hub),
                                [MemoryTransport(hub) for _ in range(4)],
                                [[0], [1], [2], [3]], tmp_path)
    elapsed = loop.time() - t0
    ticks = report.episodes[0].ticks
    period = cfg.world.dt_s / 2.0  # 50 ms: a loaded machine still keeps it
    assert ticks == cfg.world.max_ticks + 1  # ticks 0 … max_ticks
    # Deadlines come from the loop clock, from one start: the episode ends on schedule, or
    # as late as its latest tick was (a loaded machine), never later (no drift).
    worst_s = max(report.tick_jitter_ms) / 1e3
    assert ticks * period - 0.01 <= report.episodes[0].wall_s <= ticks * period + worst_s + 0.05
    assert elapsed >= ticks * period
    # Ticks start on time: a stall (a busy machine) is caught up, not carried over.
    assert float(np.median(report.tick_jitter_ms)) < 0.25 * 1e3 * period


async def test_world_gives_up_when_decoys_never_come(run_id: str) -> None:
    cfg = ExperimentConfig.model_validate({"runtime": {"ready_timeout_s": 0.1}})
    world = world_node(cfg, run_id, MemoryTransport(MemoryHub()), None)
    with pytest.raises(ExceptionGroup) as exc:
        await world.serve()
    assert exc.group_contains(NotReady, match=r"agents \[0, 1, 2, 3\] never joined")


async def test_lockstep_over_real_zenoh_sessions(tmp_path: Path, free_endpoint: str,
                                                 run_id: str) -> None:
    """World and four decoys, each its own Zenoh session in peer mode on loopback."""
    cfg = ExperimentConfig.model_validate({"seed": 2, **SHORT})
    async with AsyncExitStack() as stack:
        world_t, agents = await zenoh_team(stack, free_endpoint)
        report, trace = await run_nodes(cfg, run_id, world_t, agents, [[0], [1], [2], [3]],
                                        tmp_path)
    assert report.complete and report.episodes[0].late_actions == 0
    _assert_same(trace, run_inprocess(cfg.world, cfg.learner, [2]), FIELDS)


class _Losing(MemoryTransport):
    """A transport that loses, once each, the messages named by (key, tick)."""

    def __init__(self, hub: MemoryHub, lose: set[tuple[str, int]]) -> None:
        super().__init__(hub)
        self.lose = set(lose)
        self.lost: list[tuple[str, int | None]] = []

    def publish(self, key: str, payload: bytes, remote_only: bool = False) -> None:
        tick: int | None = msgpack.unpackb(payload).get("tick") if payload else None
        if (key, tick) in self.lose:
            self.lose.discard((key, tick))
            self.lost.append((key, tick))
            return
        super().publish(key, payload, remote_only)


class _LateEnds(MemoryTransport):
    """A world's transport that publishes each episode's end only once every agent has
    begun the next (with the observations of its second tick; as a process may read its
    world's subscriptions in any order)."""

    def __init__(self, hub: MemoryHub) -> None:
        super().__init__(hub)
        self.held: list[tuple[str, bytes]] = []
        self.late = 0  # ends published late

    def publish(self, key: str, payload: bytes, remote_only: bool = False) -> None:
        msg = msgpack.unpackb(payload) if payload else {}
        if msg.get("kind") == "end" and msg.get("episode", 0) < 1:
            self.held.append((key, payload))
            return
        super().publish(key, payload, remote_only)
        if self.held and (msg.get("kind") == "shutdown" or msg.get("tick") == 1):
            for held in self.held:
                super().publish(*held, remote_only)
            self.late += len(self.held)
            self.held.clear()


async def test_links_of_an_episode_are_counted_when_its_end_comes_after_the_next(
        tmp_path: Path, run_id: str) -> None:
    """Every link's messages of every episode are counted, however late a process reads
    the end of an episode (its agents have begun the next)."""
    cfg = ExperimentConfig.model_validate({
        "seed": 1, "episodes": 2, "world": {"max_time_s": 1.5},
        "network": {"topology": {"name": "ring"}}})
    hub = MemoryHub()
    world_t = _LateEnds(hub)
    report, _ = await run_nodes(cfg, run_id, world_t,
                                [MemoryTransport(hub), MemoryTransport(hub)],
                                [[0, 1], [2, 3]], tmp_path)
    ticks = sum(e.ticks for e in report.episodes)
    assert world_t.late == 1 and report.complete and len(report.by_pair) == 8
    assert all(row["sent"] == ticks for row in report.by_pair.values()), report.by_pair


async def test_lockstep_recovers_lost_messages_by_asking_again(tmp_path: Path,
                                                               run_id: str) -> None:
    """A lost observation, a lost action (which carried the share its peers wait for) and
    a lost share cost a delay, not a different run: the world asks again, counted."""
    cfg = ExperimentConfig.model_validate({
        "seed": 3, **SHORT, "runtime": {"resend_after_s": 0.05, "action_deadline_s": 30.0,
                                        "peer_deadline_s": 30.0}})
    keys = Keys(run_id)
    hub = MemoryHub()
    world_t = _Losing(hub, {(keys.obs(1), 9)})
    losing = [_Losing(hub, {(keys.action(2), 5)}), _Losing(hub, {(keys.state(0), 0)})]
    report, trace = await run_nodes(cfg, run_id, world_t, [losing[0], MemoryTransport(hub),
                                                           losing[1]], [[2], [1, 3], [0]],
                                    tmp_path)
    assert world_t.lost and all(t.lost for t in losing)  # each loss really happened
    assert report.complete and report.episodes[0].late_actions == 0
    asked = {(r["tick"], tuple(r["agents"])) for r in report.resends}
    assert {(5, (2,)), (9, (1,))} <= asked
    assert not report.rejected  # answers to the requests are not bad input
    _assert_same(trace, run_inprocess(cfg.world, cfg.learner, [3]), FIELDS)


async def _team_leaves(tmp_path: Path, run_id: str, comes_back: bool
                       ) -> tuple[WorldNode, BaseException | None]:
    """A run whose every agent leaves at tick 20 of episode 0; with ``comes_back``, the
    team is started again a moment later (fresh: no checkpoints)."""
    cfg = ExperimentConfig.model_validate({"seed": 5, "episodes": 2, **SHORT,
                                           "runtime": {"rejoin_timeout_s": 1.0}})
    hub = MemoryHub()
    world = world_node(cfg, run_id, MemoryTransport(hub), tmp_path)

    def team() -> asyncio.Task[object]:
        proc = AgentProcess(MemoryTransport(hub), run_id, [0, 1, 2, 3], make_agent)
        return asyncio.ensure_future(proc.serve())

    first = team()
    serving = asyncio.ensure_future(world.serve())
    while world._now_tick < 20:
        await asyncio.sleep(0.001)
    first.cancel()  # its tokens go: the world sees every agent leave
    again = None
    if comes_back:
        await asyncio.sleep(0.2)
        again = team()
    try:
        await serving
        failure = None
    except BaseException as exc:
        failure = exc
    finally:
        if again is not None:
            await again
        assert world.trace is not None
        world.trace.close()
    return world, failure


def _played_by_someone(trace_csv: Path) -> pd.DataFrame:
    """Per recorded (episode, tick): whether some agent's action was taken."""
    df = pd.read_csv(trace_csv)
    acted = df[[c for c in df.columns if c.startswith("action_")]].notna().any(axis=1)
    return acted.groupby([df["episode"], df["tick"]]).any()


async def test_a_run_whose_team_is_gone_stops_naming_who_left_when(tmp_path: Path,
                                                                   run_id: str) -> None:
    world, failure = await _team_leaves(tmp_path, run_id, comes_back=False)
    assert isinstance(failure, ExceptionGroup)
    gone = failure.subgroup(TeamGone)
    assert gone is not None
    assert re.search(r"none came back within 1 s .*agent 0 left at episode 0 tick 2\d",
                     str(gone.exceptions[0]))
    assert "agent 3 left at episode 0 tick" in world.report.stopped
    (episode,) = world.report.episodes  # episode 1 never began
    assert not episode.complete and episode.ticks in range(20, 25)
    played = _played_by_someone(tmp_path / "trace.csv")
    assert played.all() and len(played) == episode.ticks  # no tick nobody played


async def test_a_run_waits_for_its_team_to_come_back(tmp_path: Path, run_id: str) -> None:
    world, failure = await _team_leaves(tmp_path, run_id, comes_back=True)
    assert failure is None and world.report.complete
    first, second = world.report.episodes
    assert first.complete and second.complete and first.paused_s >= 0.2
    played = _played_by_someone(tmp_path / "trace.csv")
    assert played.all()  # the ticks of the pause were not played by nobody
    assert len(played) == first.ticks + second.ticks  # each recorded once


async def test_a_damaged_checkpoint_is_reported_and_its_agent_rejoins_fresh(
        tmp_path: Path, run_id: str, caplog: pytest.LogCaptureFixture) -> None:
    cfg = ExperimentConfig.model_validate({"seed": 6, **SHORT})
    hub = MemoryHub()
    world = world_node(cfg, run_id, MemoryTransport(hub), tmp_path)
    saved = tmp_path / "checkpoints"

    def agents(ids: list[int]) -> asyncio.Task[object]:
        proc = AgentProcess(MemoryTransport(hub), run_id, ids, make_agent, saved)
        return asyncio.ensure_future(proc.serve())

    others, third = agents([0, 1, 2]), agents([3])
    serving = asyncio.ensure_future(world.serve())
    while world._now_tick < 15:
        await asyncio.sleep(0.001)
    third.cancel()
    with contextlib.suppress(asyncio.CancelledError):
        await third  # its tokens withdrawn
    for slot in ("a", "b"):  # both files of its checkpoint broken
        (saved / f"agent-3.{slot}.ckpt").write_bytes(b"\x93 not a checkpoint")
    again = agents([3])
    report = await serving
    await asyncio.gather(others, again)
    assert world.trace is not None
    world.trace.close()
    assert report.complete and report.rejected_by_agents["damaged_checkpoint"] == 1
    assert (f"its checkpoint ({saved / 'agent-3.a.ckpt'} or {saved / 'agent-3.b.ckpt'}) "
            f"cannot be read") in caplog.text


def test_an_episode_is_reported_once_per_agent(run_id: str) -> None:
    world = world_node(ExperimentConfig(), run_id, MemoryTransport(MemoryHub()), None)
    report = encode(LinkReport(episode=0, agent=1, rows=((0, 5, 4, 1, 0, 0),), published=9))
    key = Keys(run_id).link_report(1)
    for _ in range(3):  # the agent's report, and two copies of it (a replay)
        world._on_links(Delivery(key, report))
    assert world.report.by_pair["0->1"]["sent"] == 5 and world.report.agent_published == 9
    assert world.report.rejected["duplicate"] == 2


async def test_a_refusal_is_said_while_the_run_goes_on(tmp_path: Path, run_id: str) -> None:
    """The world says a new reason of refusal soon after (its progress carries what it
    refused so far, with an example), and a watcher's view shows it before the episode
    ends: an author sees why an action was dropped as it happens."""
    from comms.codec import decode
    from comms.messages import Action, Progress
    from experiments.watch import RunView

    # Long enough that the news (REFUSAL_NEWS_S after the refusal) comes within the episode
    # on a fast machine too: 3000 ticks took 0.2 s on one.
    ticks = 30_000
    cfg = ExperimentConfig.model_validate({"scenario": "null", "world": {"ticks": ticks}})
    hub, keys = MemoryHub(), Keys(run_id)
    rogue, listener = MemoryTransport(hub), MemoryTransport(hub)
    control = listener.subscribe(keys.control)
    world = world_node(cfg, run_id, MemoryTransport(hub), tmp_path)
    procs = [AgentProcess(MemoryTransport(hub), run_id, [i], make_agent) for i in range(4)]
    said: list[Progress] = []

    async def forge_once_then_listen() -> None:
        while not world._now_tick:  # the run is under way
            await asyncio.sleep(0.01)
        rogue.publish(keys.action(1), encode(Action(
            schema_name="null", schema_version=1, episode=0, tick=world._now_tick, agent=1,
            data={"a": 5})))
        async for d in control:
            msg = decode(d.payload, d.key)
            if isinstance(msg, Progress) and msg.rejected:
                said.append(msg)
                return

    async with asyncio.timeout(120), asyncio.TaskGroup() as tg:
        for p in procs:
            tg.create_task(p.serve())
        listening = tg.create_task(forge_once_then_listen())
        tg.create_task(world.serve())
    if world.trace is not None:
        world.trace.close()
    assert listening.done() and said
    first = said[0]
    assert first.tick < ticks - 1  # said while the episode went on
    assert first.rejected["bad_payload"] == 1
    view = RunView(run_id)
    view.take(first)
    [line] = view.refusals()
    assert re.fullmatch(r"the world refused 1 action\(s\): bad_payload \(e\.g\. agent 1, "
                        r"episode 0 tick \d+: action a = 5: not below 2 \(its range is "
                        r"\[low, high\) = \[0, 2\)\)\)", line), line
