"""Process entry points (``decoynet world``, ``decoynet agent``) and the launcher, for any
scenario.

The launcher (``decoynet run``) starts the world and the agent processes in a process
group of their own: the world's session is the run's Zenoh router, on one endpoint
(which also lets anyone watch the run), and the agents are its clients, so that one
publication of an agent reaches the world and its peers through the world's process
(Zenoh fans it out there, without Python). The launcher follows the run as one more
client, waits for the processes, and writes the run directory:

=================  ==========================================================
``config.toml``    the resolved configuration
``run.json``       run id, seed, command line, versions, status (complete or not)
``processes.json`` role → pid, written as soon as the children start
``trace.csv``      what the world records, every action and report, per (episode, tick,
                   agent)
``decisions.csv``  what each agent acted on, per action (the record ``decoynet replay``
                   recomputes the run from)
``world.json``     the world's report: late actions and rejected messages
``metrics.json``   the scenario's metrics per episode
``logs/``          each child's output
=================  ==========================================================
"""

from __future__ import annotations

import asyncio
import contextlib
import gc
import json
import logging
import os
import platform
import secrets
import signal
import socket
import sys
import time
from collections.abc import Awaitable, Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, TypeVar

from pydantic import BaseModel

from agents.node import AgentProcess
from agents.protocol import Agent
from comms.blame import Blame
from comms.codec import decode_delivery
from comms.errors import MalformedMessage, ScenarioFailed, TransportError
from comms.keys import Keys
from comms.loop import EventLoop
from comms.loop import chosen as chosen_loop
from comms.messages import EpisodeEnd, Info, Progress
from comms.session import SessionConfig
from comms.transport import Subscription, Transport
from comms.zenoh_transport import ZenohTransport
from experiments.config import ExperimentConfig
from experiments.errors import ExperimentError
from experiments.records import write_atomic, write_json
from experiments.scenarios import resolve
from experiments.toml_out import to_toml
from world.node import WorldNode
from world.protocol import World
from world.recorder import TraceWriter

log = logging.getLogger(__name__)

#: The launcher runs on asyncio's own loop: it puts its children in one process group,
#: which uvloop's subprocess API cannot do. It is off every tick's path (the world and the
#: agents exchange their messages directly), so its loop costs a run nothing.
LAUNCHER_LOOP: EventLoop = "asyncio"
T = TypeVar("T")


#: What the launcher does when an agent process fails.
RestartPolicy = Literal["never", "on-failure"]

#: The exit status of a command whose scenario's own code raised (decoynet's own clear
#: errors exit 2, its bugs 70).
SCENARIO_EXIT = 3


class ChildFailed(ExperimentError):
    """A child process exited with an error; the message carries its last output, and
    ``result`` what the run produced all the same (None when the world itself failed);
    ``exit_status``: the launcher's (:data:`SCENARIO_EXIT` when the scenario's code
    raised in a child)."""

    def __init__(self, message: str, result: LaunchResult | None = None,
                 exit_status: int = 2) -> None:
        super().__init__(message)
        self.result = result
        self.exit_status = exit_status


def new_run_id() -> str:
    """A fresh run id: time and randomness, valid as a key chunk."""
    return time.strftime("%Y%m%d-%H%M%S") + "-" + secrets.token_hex(3)


def check_endpoint_free(endpoint: str) -> None:
    """Refuse a ``tcp/``/``tls/`` HOST:PORT endpoint that this machine cannot listen on
    (in use, or not an address of this machine), at once, naming it."""
    proto, _, address = endpoint.partition("/")
    host, _, port = address.rpartition(":")
    if proto not in ("tcp", "tls") or not port.isdigit():
        return
    try:
        with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            s.bind((host.strip("[]"), int(port)))
    except OSError as exc:
        raise ExperimentError(f"--listen {endpoint}: cannot listen there: {exc.strerror}"
                              ) from exc


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that was free a moment ago on ``host``."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        port: int = s.getsockname()[1]
        return port


async def until_signal(coro: Awaitable[T]) -> T:
    """Run ``coro``; SIGINT or SIGTERM cancels it (so its cleanup runs) and re-raises."""
    loop = asyncio.get_running_loop()
    task = asyncio.ensure_future(coro)
    received: list[int] = []

    def stop(signum: int) -> None:
        received.append(signum)
        task.cancel()

    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop, sig)
    try:
        return await task
    except asyncio.CancelledError:
        if received:
            raise KeyboardInterrupt(signal.Signals(received[0]).name) from None
        raise
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.remove_signal_handler(sig)


def run_info(cfg: ExperimentConfig, run: str, world: World) -> Info:
    """The configuration the world announces to every agent of run ``run`` (a custom
    topology's file is read here, once, and travels inlined)."""
    network = cfg.network.model_copy(update={"topology": cfg.network.topology.inlined()})
    rt = cfg.runtime
    return Info(
        run=run, scenario=cfg.scenario, schema_name=world.schema.name,
        schema_version=world.schema.version, n_agents=world.n_agents, episodes=cfg.episodes,
        seed=cfg.seed, world=cfg.world.model_dump(mode="json"),
        learner=cfg.learner.model_dump(mode="json"), realtime=rt.realtime, speed=rt.speed,
        dt_s=world.dt_s, peer_deadline_s=rt.peer_deadline_s,
        network=network.model_dump(mode="json"), rejoin=rt.rejoin,
        checkpoint_every=rt.checkpoint_every, position_field=cfg.plugin.position or "")


def world_node(cfg: ExperimentConfig, run: str, transport: Transport,
               out: Path | None) -> WorldNode:
    """The world node of run ``run`` for ``cfg`` on ``transport``, recording its trace and
    its link events (a header only on an ideal network) in ``out``; the caller closes
    ``node.trace``."""
    with Blame(cfg.scenario, "world (made from its [world] table)"):
        world = cfg.plugin.world(cfg.world)
    trace = None
    if out is not None:
        trace = TraceWriter(out / "trace.csv", world.schema, world.n_agents, world.dt_s,
                            ages=not cfg.network.ideal)
        trace.log_links(out / "links.csv")
        trace.log_decisions(out / "decisions.csv")
    return WorldNode(transport, world, run_info(cfg, run, world), cfg.runtime, trace)


def make_agent(info: Info, agent: int) -> Agent:
    """Agent ``agent`` of the run ``info`` describes, made by its scenario's plug-in. The
    agents of one process share their (frozen) parameters: read once, not once each."""
    plugin = resolve(info.scenario)
    world, learner = _params(info)
    with Blame(info.scenario, "agent (made from its [world] and [learner] tables)"):
        return plugin.agent(world, learner, agent)


_read: tuple[Info, tuple[BaseModel, BaseModel]] | None = None


def _params(info: Info) -> tuple[BaseModel, BaseModel]:
    """The world and learner parameters of the run ``info`` describes (those of the last
    ``info`` read, when it is the same)."""
    global _read
    if _read is None or _read[0] != info:
        plugin = resolve(info.scenario)
        _read = info, (plugin.world_params.model_validate(info.world),
                       plugin.learner_params.model_validate(info.learner))
    return _read[1]


#: The garbage collector's thresholds in a run's processes once they are warm: young
#: objects are looked at every 50 000 allocations, not every 700 (Python's default), and
#: the older generations as rarely in proportion. A tick makes thousands of objects that
#: their references free; those the collector looked at each time cost a process of 64
#: decoys 3.5 ms a tick (11 full collections in 200 ticks, measured).
GC_THRESHOLDS = (50_000, 20, 100)


@contextlib.contextmanager
def collected_rarely() -> Iterator[None]:
    """Collect garbage at :data:`GC_THRESHOLDS` within the block (a run in this process,
    which makes as many objects a tick as a run's processes do), as before it after."""
    before = gc.get_threshold()
    gc.set_threshold(*GC_THRESHOLDS)
    try:
        yield
    finally:
        gc.set_threshold(*before)


async def frozen_once_warm(warm: asyncio.Event, serving: Awaitable[T]) -> T:
    """Await ``serving``; once ``warm`` is set (the first tick played), freeze what this
    process made so far out of the garbage collector's sight, and collect at
    :data:`GC_THRESHOLDS`. What is frozen lives for the whole run (the modules, and the
    kernels that agents load as they start, at their first tick): a full collection then
    walks only what the run made since. For a process's entry point only: the freeze and
    the thresholds are the whole process's."""

    async def freeze() -> None:
        await warm.wait()
        gc.freeze()
        gc.set_threshold(*GC_THRESHOLDS)

    freezer = asyncio.ensure_future(freeze())
    try:
        return await serving
    finally:
        freezer.cancel()


async def world_process(
    cfg: ExperimentConfig, run: str, session: SessionConfig, out: Path | None
) -> LaunchResult:
    """``decoynet world``: serve one run; write its run directory in ``out`` (as
    ``decoynet run`` does: ``run.json``, ``config.toml``, ``trace.csv``, ``world.json``,
    ``metrics.json``)."""
    node: WorldNode | None = None
    result = LaunchResult(run_id=run, out=out or Path(), complete=False,
                          endpoint=",".join(session.listen))
    status = "failed"
    if out is not None:
        write_json(out / "run.json", _run_record(run, cfg, "running"))
        write_atomic(out / "config.toml", to_toml(cfg.model_dump(mode="json")))
    session = session.model_copy(update={"max_message_bytes": cfg.runtime.max_message_bytes})
    try:
        async with ZenohTransport.open(session) as transport:
            node = world_node(cfg, run, transport, out)
            report = await frozen_once_warm(node.warm, node.serve())
            status = "complete" if report.complete else "incomplete"
    except (asyncio.CancelledError, KeyboardInterrupt):
        status = "interrupted"
        raise
    finally:
        if node is not None:
            if node.trace is not None:
                node.trace.close()
            result.world = node.report.as_dict()
            result.complete = status == "complete"
        if out is not None and node is not None:
            write_json(out / "world.json", result.world)
            _collect(cfg, result, out)
            write_json(out / "run.json", {**_run_record(run, cfg, status),
                                          "stopped": node.report.stopped})
    return result


async def agent_process(run: str, ids: Sequence[int], session: SessionConfig,
                        checkpoint_dir: Path | None = None) -> dict[str, Any]:
    """``decoynet agent``: host agents ``ids`` until the world shuts the run down."""
    async with ZenohTransport.open(session) as transport:
        agents = AgentProcess(transport, run, ids, make_agent, checkpoint_dir)
        stats = await frozen_once_warm(agents.warm, agents.serve())
    return {"rejected": dict(stats.rejected), "stale_peer_ticks": stats.stale_peer_ticks,
            "episodes": stats.episodes, "acts_together": dict(stats.acts_together)}


@dataclass
class LaunchOptions:
    """How ``decoynet run`` lays out its processes."""

    out: Path
    listen: str | None = None
    agents_per_process: int = 1
    run_id: str | None = None
    verbose: int = 0
    child_grace_s: float = 5.0
    restart: RestartPolicy = "never"
    restart_limit: int = 3
    secure: Path | None = None
    on_progress: Callable[[str], None] | None = None


@dataclass
class LaunchResult:
    """What a launched run produced."""

    run_id: str
    out: Path
    complete: bool
    episodes: list[dict[str, Any]] = field(default_factory=list)
    world: dict[str, Any] = field(default_factory=dict)
    endpoint: str = ""
    failures: list[str] = field(default_factory=list)


def _child(args: list[str]) -> list[str]:
    return [sys.executable, "-m", "experiments.cli", *args]


def _cause(log: Path) -> str:
    """The scenario's failure a child's log ends with (its one-line error)."""
    lines = [x for x in _tail(log, 40).splitlines() if "error: the scenario" in x]
    return lines[-1].split("error: ", 1)[1] if lines else "the scenario's code raised"


def _tail(path: Path, lines: int = 15) -> str:
    try:
        text = path.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError:
        return ""
    return "\n".join(text[-lines:])


async def launch(cfg: ExperimentConfig, opts: LaunchOptions) -> LaunchResult:
    """Run ``cfg`` as a world process and agent processes over Zenoh on this machine."""
    run_id = opts.run_id or new_run_id()
    out = opts.out
    proto = "tls" if opts.secure else "tcp"
    endpoint = opts.listen or f"{proto}/127.0.0.1:{free_port()}"
    check_endpoint_free(endpoint)
    (out / "logs").mkdir(parents=True, exist_ok=True)
    config_path = out / "config.toml"
    write_json(out / "run.json", _run_record(run_id, cfg, "running"))
    write_atomic(config_path, to_toml(cfg.model_dump(mode="json")))
    child_session = ["--connect", endpoint]
    verbose = ["-v"] * opts.verbose
    n = cfg.n_agents
    k = max(1, opts.agents_per_process)
    if opts.secure is not None and k > 1:
        raise ExperimentError("--secure gives each agent its own certificate: use one agent "
                              "per process (--agents-per-process 1)")
    # Short tries: the launcher never waits long for a session that is no longer needed.
    follower = SessionConfig(mode="client", connect=(endpoint,), connect_timeout_s=1.0)
    if opts.secure is not None:
        _secure_dir(opts.secure, run_id, n)
        follower = follower.model_copy(update={"config_file": opts.secure / "router.json5"})

    def zconf(role: str) -> list[str]:
        if opts.secure is None:
            return []
        return ["--zenoh-config", str(opts.secure / f"{role}.json5")]

    groups = [list(range(s, min(s + k, n))) for s in range(0, n, k)]
    specs = {"world": _child([*verbose, "world", "--run-id", run_id, "--config",
                              str(config_path), "--out", str(out), "--listen", endpoint,
                              *zconf("world")])}
    for ids in groups:
        # A group is a range of ids: its first and last name it (64 ids would not fit a
        # file name).
        role = f"agent-{ids[0]}-{ids[-1]}" if len(ids) > 1 else f"agent-{ids[0]}"
        specs[role] = _child([*verbose, "agent", "--run-id", run_id, "--id",
                              ",".join(map(str, ids)), "--checkpoint-dir",
                              str(out / "checkpoints"), *child_session, *zconf(role)])
    result = LaunchResult(run_id=run_id, out=out, complete=False, endpoint=endpoint)
    children = _Children(out, specs, opts)
    children.stop_on_agent_error = cfg.runtime.agent_errors == "stop"
    status = "failed"
    try:
        for role in specs:
            await children.spawn(role)
        progress = None
        if opts.on_progress:
            opts.on_progress(f"run {run_id}: world + {len(groups)} agent process(es) on "
                             f"{endpoint}")
            progress = asyncio.create_task(
                _report_progress(follower, run_id, cfg.episodes, opts.on_progress),
                name="launcher-progress")
        try:
            await children.supervise()
        finally:
            if progress is not None:
                progress.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await progress
        status = "complete"
    except (asyncio.CancelledError, KeyboardInterrupt):
        status = "interrupted"
        raise
    finally:
        await _stop_all(children.procs, children.pgid, opts.child_grace_s)
        world_json = out / "world.json"
        if world_json.exists():
            with contextlib.suppress(ValueError, OSError):
                result.world = json.loads(world_json.read_text(encoding="utf-8"))
        if status == "complete" and not result.world.get("complete", False):
            status = "incomplete"
        if children.failures:  # a process died of an error: never a complete run
            status = "failed"
        result.complete = status == "complete"
        result.failures = children.failures
        _collect(cfg, result, out)
        write_json(out / "run.json", {**_run_record(run_id, cfg, status),
                                      "stopped": children.stopped
                                      or result.world.get("stopped", ""),
                                      "restarts": children.restarts,
                                      "pids": children.pids,
                                      "failures": children.failures})
    if children.failures:
        raise ChildFailed("\n".join(children.failures), result)
    return result


async def run_in_memory(cfg: ExperimentConfig, out: Path, run_id: str | None = None,
                        agents_per_process: int = 1) -> LaunchResult:
    """Run ``cfg`` in this process: the same world node and agent processes as
    :func:`launch`, over the in-memory transport, with the same network, faults and run
    directory; a lock-step run gives the same trace as over Zenoh."""
    from comms.memory import MemoryHub, MemoryTransport

    run_id = run_id or new_run_id()
    write_json(out / "run.json", {**_run_record(run_id, cfg, "running"), "transport": "memory"})
    write_atomic(out / "config.toml", to_toml(cfg.model_dump(mode="json")))
    hub = MemoryHub()
    node = world_node(cfg, run_id, MemoryTransport(hub), out)
    n, k = cfg.n_agents, max(1, agents_per_process)
    procs = [AgentProcess(MemoryTransport(hub), run_id, list(range(s, min(s + k, n))),
                          make_agent, out / "checkpoints") for s in range(0, n, k)]
    status, stopped = "failed", ""
    try:
        try:
            with collected_rarely():
                async with asyncio.TaskGroup() as tg:
                    for proc in procs:
                        tg.create_task(proc.serve(), name=f"agents-{proc.ids[0]}")
                    await asyncio.sleep(0)
                    report = await tg.create_task(node.serve(), name="world")
        except* ScenarioFailed as failed:
            first: BaseException = failed
            while isinstance(first, BaseExceptionGroup):  # the groups keep their nesting
                first = first.exceptions[0]
            stopped = str(first)
            raise
        status = "complete" if report.complete else "incomplete"
    except (asyncio.CancelledError, KeyboardInterrupt):
        status = "interrupted"
        raise
    finally:
        if node.trace is not None:
            node.trace.close()
        result = LaunchResult(run_id=run_id, out=out, complete=status == "complete",
                              world=node.report.as_dict())
        write_json(out / "world.json", result.world)
        _collect(cfg, result, out)
        write_json(out / "run.json", {**_run_record(run_id, cfg, status),
                                      "stopped": stopped or node.report.stopped,
                                      "transport": "memory"})
    return result


class _Children:
    """The launcher's child processes: one process group, restarts, failures."""

    def __init__(self, out: Path, specs: dict[str, list[str]], opts: LaunchOptions) -> None:
        self.out = out
        self.specs = specs
        self.opts = opts
        self.procs: dict[str, asyncio.subprocess.Process] = {}
        self.pgid: int | None = None
        self.restarts: dict[str, int] = {}
        self.failures: list[str] = []
        self.pids: dict[str, list[int]] = {}
        self.stopped = ""  # the scenario's failure that stopped the run, if one did
        self.stop_on_agent_error = True

    def log(self, role: str) -> Path:
        return self.out / "logs" / f"{role}.log"

    async def spawn(self, role: str, extra: Sequence[str] = ()) -> None:
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        with self.log(role).open("ab") as fh:
            proc = await asyncio.create_subprocess_exec(
                *self.specs[role], *extra, stdin=asyncio.subprocess.DEVNULL, stdout=fh,
                stderr=asyncio.subprocess.STDOUT, env=env,
                process_group=0 if self.pgid is None else self.pgid,
            )
        self.pgid = proc.pid if self.pgid is None else self.pgid
        self.procs[role] = proc
        self.pids.setdefault(role, []).append(proc.pid)
        write_json(self.out / "processes.json",
                   {"launcher": os.getpid(), **{r: p.pid for r, p in self.procs.items()}})

    async def supervise(self) -> None:
        """Wait for the world; restart or record failed agents; a failed world is fatal."""
        waits = {asyncio.ensure_future(p.wait()): role for role, p in self.procs.items()}
        world_done = False
        while waits:
            timeout = self.opts.child_grace_s if world_done else None
            done, _ = await asyncio.wait(waits, timeout=timeout,
                                         return_when=asyncio.FIRST_COMPLETED)
            if not done:  # the world finished but some agents linger
                log.warning("agent processes still running %.1f s after the world ended",
                            self.opts.child_grace_s)
                break
            for fut in done:
                role, rc = waits.pop(fut), fut.result()
                if role == "world":
                    if rc == SCENARIO_EXIT:
                        self.stopped = _cause(self.log(role))
                    if rc != 0:
                        # The agents notice by themselves and stop with their own error;
                        # give them the time to before the launcher stops them.
                        if waits:
                            await asyncio.wait(waits, timeout=self.opts.child_grace_s)
                        for other in waits:
                            other.cancel()
                        raise ChildFailed(f"world exited with status {rc}:\n"
                                          f"{_tail(self.log(role))}",
                                          exit_status=SCENARIO_EXIT if self.stopped else 2)
                    world_done = True
                elif rc == SCENARIO_EXIT and self.stop_on_agent_error:
                    self.failures.append(f"{role} exited with status {rc}:\n"
                                         f"{_tail(self.log(role))}")
                    self.stopped = _cause(self.log(role))
                    raise ChildFailed(f"{role}: {self.stopped} (the run stops: set "
                                      f"runtime.agent_errors = \"continue\" to go on "
                                      f"without it)", exit_status=SCENARIO_EXIT)
                elif rc != 0 and not world_done:
                    tries = self.restarts.get(role, 0)
                    if self.opts.restart == "on-failure" and tries < self.opts.restart_limit:
                        self.restarts[role] = tries + 1
                        log.warning("%s exited with status %d; restart %d of %d", role, rc,
                                    tries + 1, self.opts.restart_limit)
                        await self.spawn(role)
                        waits[asyncio.ensure_future(self.procs[role].wait())] = role
                    else:
                        self.failures.append(f"{role} exited with status {rc}:\n"
                                             f"{_tail(self.log(role))}")


async def _report_progress(session: SessionConfig, run_id: str, episodes: int,
                           say: Callable[[str], None]) -> None:
    """Print a line with a bar as each episode ends (from the world's control key)."""
    for _ in range(30):  # the world's router comes up within seconds, or the run fails
        try:
            async with ZenohTransport.open(session) as follower:
                await _print_progress(follower.subscribe(Keys(run_id).control), episodes,
                                      say)
                return
        except TransportError as exc:  # the run goes on; only its progress is not shown
            log.debug("no progress yet: %s", exc)
    log.warning("no progress lines: the launcher could not follow the run")


async def _print_progress(control: Subscription, episodes: int,
                          say: Callable[[str], None]) -> None:
    """A line as each episode ends (with its health) and every few seconds within one."""
    done, ticks_done = 0, 0
    t0 = time.monotonic()
    async for d in control:
        try:
            msg = decode_delivery(d)
        except MalformedMessage:
            continue
        if isinstance(msg, Progress):
            rate = (ticks_done + msg.tick) / max(time.monotonic() - t0, 1e-9)
            left = (ticks_done / done * episodes - ticks_done - msg.tick) if done else None
            until = f", ETA {left / rate:.0f} s" if left is not None and rate > 0 else ""
            say(f"  episode {msg.episode + 1}/{episodes}: tick {msg.tick} "
                f"({rate:.0f} ticks/s{until})")
        elif isinstance(msg, EpisodeEnd):
            done, ticks_done = done + 1, ticks_done + msg.ticks
            width = 20
            bar = "#" * round(width * done / episodes)
            eta = (time.monotonic() - t0) / done * (episodes - done)
            jitter = (f", largest tick jitter {msg.max_tick_jitter_ms:.1f} ms"
                      if msg.max_tick_jitter_ms > 0 else "")
            say(f"  [{bar:<{width}}] episode {done}/{episodes} ({msg.ticks} ticks, "
                f"{msg.late_actions} late actions{jitter}), ETA {eta:.0f} s")
            warning = health_warning(msg.late_actions, msg.actions)
            if warning:
                say(warning)


def health_warning(late: int, actions: int) -> str | None:
    """A warning when more than 1 % of the actions were late: the agents then played on
    a network other than the one configured."""
    if actions == 0 or late <= 0.01 * actions:
        return None
    return (f"  warning: {late} of {actions} actions ({100 * late / actions:.0f} %) missed "
            f"their tick: the agents did not keep up, so the network they saw is not the one "
            f"configured (slow the run down: a lower --speed, lock-step, or fewer agents per "
            f"core)")


async def _stop_all(procs: dict[str, asyncio.subprocess.Process], pgid: int | None,
                    grace_s: float) -> None:
    live = [p for p in procs.values() if p.returncode is None]
    if not live:
        return
    for p in live:
        with contextlib.suppress(ProcessLookupError):
            p.send_signal(signal.SIGTERM)
    try:
        async with asyncio.timeout(grace_s):
            await asyncio.gather(*(p.wait() for p in live))
    except TimeoutError:
        if pgid is not None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(pgid, signal.SIGKILL)
        await asyncio.gather(*(p.wait() for p in live))


def _collect(cfg: ExperimentConfig, result: LaunchResult, out: Path) -> LaunchResult:
    trace_path = out / "trace.csv"
    if not trace_path.exists():
        return result
    measure = cfg.plugin.metrics
    # Only the episodes played to their end: a run stopped in the middle of one leaves
    # its first ticks in the trace, but they are no episode of the scenario. A scenario
    # without metrics gets what the world knows of each: its ticks, late actions and time.
    played = [e for e in result.world.get("episodes", []) if e.get("complete")]
    try:
        measured = ([{k: e[k] for k in ("episode", "ticks", "late_actions", "wall_s")}
                     for e in played] if measure is None
                    else measure(cfg.world, cfg.learner, trace_path, cfg.seed))
    except ValueError as exc:
        log.warning("no metrics: %s", exc)
        return result
    result.episodes = measured[:len(played)]
    write_json(out / "metrics.json", run_json(cfg, result))
    return result


def run_json(cfg: ExperimentConfig, result: LaunchResult) -> dict[str, Any]:
    """The ``--json`` document of a run."""
    late = sum(e.get("late_actions", 0) for e in result.world.get("episodes", []))
    return {
        "seed": cfg.seed,
        "run_id": result.run_id,
        "complete": result.complete,
        "scenario": cfg.scenario,
        "episodes": result.episodes,
        "late_actions": late,
        "rejected": result.world.get("rejected", {}),
        "late_or_early": result.world.get("late_or_early", {}),
        "outages": result.world.get("outages", []),
        "links": result.world.get("links"),
    }


def _run_record(run_id: str, cfg: ExperimentConfig, status: str) -> dict[str, Any]:
    import numpy as np

    return {
        "run_id": run_id, "seed": cfg.seed, "episodes": cfg.episodes, "status": status,
        "argv": sys.argv, "time": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "python": platform.python_version(), "numpy": np.__version__,
        "host": platform.node(), "event_loop": chosen_loop(),
    }


def _secure_dir(path: Path, run_id: str, n_agents: int) -> None:
    """Use the credentials in ``path``, made for this run; make them if there are none."""
    from comms import secure

    if not (path / "ca.pem").exists():
        secure.init(path, run_id, n_agents)
        return
    missing = [r for r in secure.roles(n_agents) if not (path / f"{r}.json5").exists()]
    if missing:
        raise ExperimentError(f"{path} lacks credentials for {missing}; run `decoynet secure "
                              f"init {path} --run-id {run_id} --agents {n_agents}`")
    text = (path / "world.json5").read_text(encoding="utf-8")
    if f"decoynet/v1/{run_id}/" not in text:
        raise ExperimentError(f"the credentials in {path} were made for another run id; "
                              f"pass that --run-id, or init new ones")
    secure.check_issued(path, secure.roles(n_agents))

