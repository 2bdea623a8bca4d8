"""``decoynet chaos``: a nemesis strikes a multi-process lock-step run, then a checker
tests what must hold of it, in the manner of Jepsen's nemesis and checker.

The nemesis follows the run's trace and strikes at seeded ticks of seeded episodes: it
SIGKILLs an agent process (the launcher restarts it, which rejoins from its checkpoint),
SIGSTOPs an agent or the world for longer than the action deadline and then SIGCONTs it,
and floods the run's endpoint as a garbage client (:func:`experiments.nemesis.flood`).
Partitions of the agent network and their heals, and bursts of loss, are scheduled in the
run's own network configuration, so that a replay sees them too.

The checker then tests every invariant of :data:`INVARIANTS` on the run directory.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import json
import os
import signal
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from comms.errors import TransportError
from experiments.config import ExperimentConfig
from experiments.errors import ExperimentError
from experiments.nemesis import flood
from experiments.processes import ChildFailed, LaunchOptions, LaunchResult, free_port, launch
from experiments.replay import ReplayError, replay

#: The faults a process can be struck with.
PROCESS_FAULTS = ("kill_agent", "pause_agent", "pause_world", "flood")

#: What the checker tests, with what each means.
INVARIANTS: dict[str, str] = {
    "episodes_complete": "every episode of the run completed",
    "ticks_once": "every tick of every episode is recorded exactly once per agent",
    "actions_recorded": "every action the world took is in decisions.csv",
    "outages_match_kills": "an outage for every kill, of that agent in that episode, "
                           "closed by its restart, and none without a kill",
    "late_match_faults": "late actions only in an episode (or the one after) that a kill "
                         "or a pause struck, never from a flood or the network's faults, "
                         "and some from every agent paused",
    "replay_identical": "decoynet replay recomputes the trace and metrics bit for bit",
    "no_process_left": "no process of the run is alive after it",
    "memory_flat": "resident memory grew by at most 10 % from episode 10 on",
}


class ChaosError(ExperimentError):
    """A run the nemesis cannot strike (a real-time one)."""


@dataclass(frozen=True)
class Strike:
    """One fault on a process: ``kind`` of :data:`PROCESS_FAULTS` when the world reaches
    ``tick`` of ``episode``, lasting ``hold_s`` (pauses, floods)."""

    episode: int
    tick: int
    kind: str
    agent: int | None = None
    hold_s: float = 0.0


@dataclass
class ChaosReport:
    """What the nemesis did and what the checker found."""

    seed: int
    episodes: int
    out: Path
    strikes: list[Strike] = field(default_factory=list)
    faults: Counter[str] = field(default_factory=Counter)
    invariants: dict[str, bool] = field(default_factory=dict)
    reasons: dict[str, str] = field(default_factory=dict)

    @property
    def holds(self) -> bool:
        """Whether every invariant holds."""
        return all(self.invariants.values())

    def as_dict(self) -> dict[str, Any]:
        """The ``--json`` document."""
        return {"seed": self.seed, "episodes": self.episodes, "out": str(self.out),
                "faults": dict(self.faults), "invariants": self.invariants,
                "reasons": self.reasons, "holds": self.holds,
                "strikes": [vars(s) for s in self.strikes]}


def plan(cfg: ExperimentConfig, seed: int, ticks: int, strike_p: float = 0.4
         ) -> tuple[ExperimentConfig, list[Strike]]:
    """The seeded schedule: ``cfg`` with a partition and a burst of loss in each episode's
    network schedule, and about ``strike_p`` process faults per episode of ``ticks``
    ticks (none in the first, so that the run is under way)."""
    rng = np.random.default_rng(seed)
    n, deadline = cfg.n_agents, cfg.runtime.action_deadline_s
    cut = max(1, n // 2)
    events = [
        {"kind": "partition", "at_tick": int(ticks * 0.2),
         "groups": {"a": list(range(cut)), "b": list(range(cut, n))}},
        {"kind": "heal", "at_tick": int(ticks * 0.35)},
        {"kind": "set", "at_tick": int(ticks * 0.5), "params": {"drop_p": 0.6}},
        {"kind": "set", "at_tick": int(ticks * 0.6), "params": {"drop_p": 0.0}},
    ]
    faults = cfg.network.faults.model_dump(mode="json")
    faults["schedule"] = [*faults["schedule"], *events]
    network = {**cfg.network.model_dump(mode="json"), "faults": faults}
    struck = cfg.model_validate({**cfg.model_dump(mode="json"), "network": network})
    strikes = []
    for episode in range(1, cfg.episodes):
        if rng.random() >= strike_p:
            continue
        kind = PROCESS_FAULTS[int(rng.integers(len(PROCESS_FAULTS)))]
        tick = int(rng.integers(max(1, ticks // 10), max(2, ticks * 7 // 10)))
        agent = int(rng.integers(n)) if kind in ("kill_agent", "pause_agent") else None
        hold = float(rng.uniform(1.5, 3.0)) * deadline if kind.startswith("pause") else (
            2.0 if kind == "flood" else 0.0)
        strikes.append(Strike(episode, tick, kind, agent, hold))
    return struck, strikes


def _where(trace: Path) -> tuple[int, int]:
    """The (episode, tick) of the last complete row of ``trace`` ((-1, -1): none yet)."""
    try:
        with trace.open("rb") as fh:
            fh.seek(max(0, trace.stat().st_size - 4096))
            lines = fh.read().splitlines()
    except OSError:
        return -1, -1
    for line in reversed(lines[:-1] or lines):  # the last may be partial
        cells = line.split(b",", 2)
        if len(cells) > 2 and cells[0].isdigit() and cells[1].isdigit():
            return int(cells[0]), int(cells[1])
    return -1, -1


def _pid(out: Path, role: str) -> int:
    """The pid of ``role`` now (a restarted process has a new one)."""
    return int(json.loads((out / "processes.json").read_text(encoding="utf-8"))[role])


async def _strike(s: Strike, out: Path, flooding: asyncio.Event) -> None:
    """Carry out one strike (a flood: by the nemesis's one garbage client)."""
    if s.kind == "flood":
        flooding.set()
        await asyncio.sleep(s.hold_s)
        flooding.clear()
        return
    role = "world" if s.kind == "pause_world" else f"agent-{s.agent}"
    pid = _pid(out, role)
    if s.kind == "kill_agent":
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)
        return
    os.kill(pid, signal.SIGSTOP)
    try:
        await asyncio.sleep(s.hold_s)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGCONT)


async def _nemesis(strikes: list[Strike], out: Path, endpoint: str, done: asyncio.Event,
                   say: Callable[[str], None]) -> None:
    """Strike each of ``strikes`` once the run's trace reaches it, and set it to the
    episode and tick where it struck. Its garbage client is one Zenoh session on the
    run's endpoint for the whole run, flooding in bursts."""
    trace = out / "trace.csv"
    flooding = asyncio.Event()
    garbage = asyncio.ensure_future(flood(endpoint, done, on=flooding))
    try:
        await _strike_all(strikes, trace, out, done, flooding, say)
    finally:
        done.set()
        with contextlib.suppress(TransportError):  # the run ended before it connected
            await garbage


async def _strike_all(strikes: list[Strike], trace: Path, out: Path, done: asyncio.Event,
                      flooding: asyncio.Event, say: Callable[[str], None]) -> None:
    for k, planned in enumerate(strikes):
        while (at := _where(trace)) < (planned.episode, planned.tick):
            if done.is_set():
                return
            await asyncio.sleep(0.01)
        # An episode may end before the planned tick: the strike is where it lands.
        s = strikes[k] = dataclasses.replace(planned, episode=at[0], tick=at[1])
        say(f"  episode {s.episode} tick {s.tick}: {s.kind}"
            + (f" agent {s.agent}" if s.agent is not None else "")
            + (f" for {s.hold_s:.1f} s" if s.hold_s else ""))
        await _strike(s, out, flooding)


async def chaos(cfg: ExperimentConfig, out: Path, seed: int,
                say: Callable[[str], None] = lambda _: None,
                strikes: list[Strike] | None = None) -> ChaosReport:
    """Run ``cfg`` as world + agent processes over Zenoh, lock-step, under the nemesis
    (its seeded plan, or ``strikes``); then check every invariant."""
    if cfg.runtime.realtime:
        raise ChaosError("decoynet chaos checks a lock-step run (runtime.realtime = false)")
    ticks = cfg.plugin.episode_ticks(cfg.world) if cfg.plugin.episode_ticks else 100
    struck, planned = plan(cfg, seed, ticks)
    strikes = planned if strikes is None else strikes
    report = ChaosReport(seed=seed, episodes=cfg.episodes, out=out, strikes=strikes)
    report.faults.update(s.kind for s in strikes)
    report.faults.update({"partition": cfg.episodes, "loss_burst": cfg.episodes})
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    opts = LaunchOptions(out=out, listen=endpoint, restart="on-failure",
                         restart_limit=len(strikes) + 1, on_progress=say)
    done = asyncio.Event()
    nemesis = asyncio.ensure_future(_nemesis(strikes, out, endpoint, done, say))
    result: LaunchResult | None = None
    try:
        result = await launch(struck, opts)
    except ChildFailed as exc:
        result = exc.result
        report.reasons["episodes_complete"] = f"a process failed: {exc}"[:500]
    finally:
        done.set()
        await nemesis
    check(report, struck, result)
    return report


def _frames(out: Path) -> tuple[pd.DataFrame, pd.DataFrame, dict[str, Any], dict[str, Any]]:
    """The run's trace, decisions, world.json and run.json."""
    world = json.loads((out / "world.json").read_text(encoding="utf-8"))
    run = json.loads((out / "run.json").read_text(encoding="utf-8"))
    return (pd.read_csv(out / "trace.csv"), pd.read_csv(out / "decisions.csv"), world, run)


def check(report: ChaosReport, cfg: ExperimentConfig, result: LaunchResult | None) -> None:
    """Test every invariant on ``report.out``; each false one with its reason."""
    out = report.out
    try:
        trace, decisions, world, run = _frames(out)
    except (OSError, ValueError) as exc:
        for name in INVARIANTS:
            report.invariants[name] = False
            report.reasons.setdefault(name, f"the run directory cannot be read: {exc}")
        return
    checks: dict[str, Callable[[], str | None]] = {
        "episodes_complete": lambda: _episodes_complete(cfg, world, result),
        "ticks_once": lambda: _ticks_once(cfg, trace, world),
        "actions_recorded": lambda: _actions_recorded(trace, decisions),
        "outages_match_kills": lambda: _outages(report.strikes, world),
        "late_match_faults": lambda: _late(report.strikes, world),
        "replay_identical": lambda: _replays(out),
        "no_process_left": lambda: _none_left(run),
        "memory_flat": lambda: _memory(world),
    }
    for name, test in checks.items():
        try:
            why = report.reasons.get(name) or test()
        except Exception as exc:  # a record the check cannot read breaks its invariant
            why = f"the check could not be made: {type(exc).__name__}: {exc}"
        report.invariants[name] = why is None
        if why is not None:
            report.reasons[name] = why


def _episodes_complete(cfg: ExperimentConfig, world: dict[str, Any],
                       result: LaunchResult | None) -> str | None:
    episodes = world.get("episodes", [])
    if result is None or not result.complete:
        return f"the run is not complete ({world.get('stopped') or 'see run.json'})"
    unfinished = [e["episode"] for e in episodes if not e.get("complete")]
    if len(episodes) != cfg.episodes or unfinished:
        return f"{len(episodes)} of {cfg.episodes} episodes, unfinished: {unfinished}"
    return None


def _ticks_once(cfg: ExperimentConfig, trace: pd.DataFrame, world: dict[str, Any]
                ) -> str | None:
    twice = trace.duplicated(["episode", "tick", "agent"]).sum()
    if twice:
        return f"{twice} (episode, tick, agent) rows recorded twice"
    for e in world.get("episodes", []):
        rows = trace[trace["episode"] == e["episode"]]
        ticks = sorted(set(rows["tick"]))
        if ticks != list(range(e["ticks"])) or len(rows) != e["ticks"] * cfg.n_agents:
            return (f"episode {e['episode']}: {len(rows)} rows over ticks {ticks[:3]}..., "
                    f"for {e['ticks']} ticks of {cfg.n_agents} agents")
    return None


def _actions_recorded(trace: pd.DataFrame, decisions: pd.DataFrame) -> str | None:
    taken = trace[trace["late"] == 0][["episode", "tick", "agent"]]
    on_time = decisions[decisions["on_time"] == 1][["episode", "tick", "agent"]]
    missing = taken.merge(on_time, how="left", indicator=True)
    lost = missing[missing["_merge"] == "left_only"]
    if len(lost):
        first = lost.iloc[0]
        return (f"{len(lost)} actions the world took are not in decisions.csv (first: "
                f"episode {first['episode']} tick {first['tick']} agent {first['agent']})")
    return None


def _outages(strikes: list[Strike], world: dict[str, Any]) -> str | None:
    outages = list(world.get("outages", []))
    for s in (s for s in strikes if s.kind == "kill_agent"):
        # A kill at an episode's last tick may reach the world as the next one begins.
        match = next((o for o in outages if o["agent"] == s.agent
                      and o["episode"] in (s.episode, s.episode + 1)), None)
        if match is None:
            return f"no outage of agent {s.agent} for its kill at episode {s.episode}"
        outages.remove(match)
        if match["to_tick"] is None:
            return f"agent {s.agent}, killed at episode {s.episode}, never came back"
    if outages:
        return f"outages without a kill: {outages}"
    return None


def _late(strikes: list[Strike], world: dict[str, Any]) -> str | None:
    # A paused agent makes its peers wait for its share too, and a paused world may find
    # actions that came while it was stopped not yet handed over: the episode is the unit.
    struck = {s.episode + k for s in strikes if s.kind != "flood" for k in (0, 1)}
    late = {e["episode"] for e in world.get("episodes", []) if e.get("late_actions")}
    stray = sorted(late - struck)
    if stray:
        return f"late actions in episodes no kill or pause struck: {stray}"
    by_agent = {(a, e["episode"]) for e in world.get("episodes", [])
                for a, count in enumerate(e.get("late_by_agent", [])) if count}
    quiet = [(s.agent, s.episode) for s in strikes if s.kind == "pause_agent"
             and not {(s.agent, s.episode), (s.agent, s.episode + 1)} & by_agent]
    if quiet:
        return f"agents paused past the deadline with no late action: {quiet}"
    return None


def _replays(out: Path) -> str | None:
    try:
        replayed = replay(out)
    except ReplayError as exc:
        return f"the replay differs: {exc}"[:500]
    recorded = json.loads((out / "metrics.json").read_text(encoding="utf-8"))["episodes"]
    return None if replayed.episodes == recorded else "the replayed metrics differ"


def _none_left(run: dict[str, Any]) -> str | None:
    alive = []
    for role, pids in run.get("pids", {}).items():
        for pid in pids:
            try:
                with open(f"/proc/{pid}/stat", encoding="ascii") as fh:
                    if fh.read().split()[2] != "Z":
                        alive.append(f"{role} ({pid})")
            except OSError:
                continue
    return f"still running: {alive}" if alive else None


def _memory(world: dict[str, Any]) -> str | None:
    grown = {}
    for role, series in world.get("rss_mib_by_episode", {}).items():
        if not all(isinstance(x, float | int) for x in series):
            return f"{role}: resident memory not recorded for every episode: {series}"
        if len(series) < 2:
            continue
        mark = min(10, len(series) - 1)
        growth = max(series[mark:]) / series[mark] - 1.0
        if growth > 0.10:
            grown[role] = f"{100 * growth:.1f} %"
    return f"resident memory grew: {grown}" if grown else None


def format_report(report: ChaosReport) -> str:
    """The faults by kind and the invariants, one row each."""
    lines = [f"chaos, seed {report.seed}: {report.episodes} episodes in {report.out}",
             "faults: " + ", ".join(f"{k} {v}" for k, v in sorted(report.faults.items())),
             f"{'invariant':<22} {'holds':<6} meaning / why not"]
    for name, meaning in INVARIANTS.items():
        holds = report.invariants.get(name, False)
        lines.append(f"{name:<22} {'yes' if holds else 'NO':<6} "
                     f"{meaning if holds else report.reasons.get(name, '')}")
    return "\n".join(lines)
