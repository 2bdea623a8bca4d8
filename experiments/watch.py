"""``decoynet watch``: a live view of a run, from any machine that reaches its endpoint.

In a terminal it is a table refreshed every ``--every`` seconds (rich): the episode and
tick with the rate and an ETA, and per agent its latest report (for the honeypot, the last
reward and its largest average regret), the age in ticks of what it last heard of each
other agent, its late actions so far and the loss so far on each of its incoming links;
the scenario may add lines (the honeypot: miss distances and separation; a matrix game:
the CCE gap of the play so far), and what the run refused so far: the world's refusals of
actions by reason, with an example of each (the field, its value and the rule), as the
world says them (soon after a new reason), and the agents' at each episode's end. Piped,
it prints the same as one line per refresh.
"""

from __future__ import annotations

import asyncio
import sys
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

from comms.codec import decode_delivery
from comms.errors import MalformedMessage
from comms.keys import PREFIX
from comms.messages import (
    Action,
    EpisodeEnd,
    Info,
    LinkReport,
    Observation,
    Progress,
    Shutdown,
)
from comms.payload import Payload
from comms.session import SessionConfig
from comms.transport import Transport
from comms.zenoh_transport import ZenohTransport
from experiments.scenarios import Scenario, ScenarioError, resolve

#: Link events that lost the message (the others delayed or duplicated it).
LOST = frozenset(("dropped", "dropped_burst", "link_down", "agent_down", "partitioned",
                  "out_of_range"))

#: The messages a view folds in.
Watched = Observation | Action | Info | EpisodeEnd | Progress | LinkReport


@dataclass
class RunView:
    """What a watcher knows of one run."""

    run: str
    episode: int = 0
    tick: int = 0
    info: Info | None = None
    obs: dict[int, Payload] = field(default_factory=dict)
    reports: dict[int, Payload] = field(default_factory=dict)
    ages: dict[int, dict[int, int]] = field(default_factory=dict)  # agent → peer → age
    observed: dict[int, set[int]] = field(default_factory=dict)  # ticks sensed, per agent
    acted: dict[int, set[int]] = field(default_factory=dict)  # ticks acted, per agent
    lost: Counter[tuple[int, int]] = field(default_factory=Counter)  # (src, dst) lost
    reported: Counter[int] = field(default_factory=Counter)  # actions seen per agent
    joint: dict[int, dict[int, Payload]] = field(default_factory=dict)  # tick → actions
    clock: tuple[float, int] | None = None  # (wall time, tick) when first seen
    played: int | None = None  # ticks of the last episode that ended
    refused: dict[str, int] = field(default_factory=dict)  # the world's, by reason
    examples: dict[str, str] = field(default_factory=dict)  # reason → an example
    refused_by_agents: Counter[str] = field(default_factory=Counter)

    def take(self, msg: Watched) -> None:
        """Fold one message into the view."""
        if isinstance(msg, Info):
            self.info = msg
            return
        if isinstance(msg, Progress):
            self.refused, self.examples = msg.rejected, msg.rejected_examples
            return
        if isinstance(msg, LinkReport):
            self.refused_by_agents.update(msg.rejected)
            return
        if isinstance(msg, EpisodeEnd):
            self.played = msg.ticks
            return
        if msg.episode > self.episode:  # a new episode: its counts start afresh
            self.observed, self.acted, self.joint, self.clock = {}, {}, {}, None
        if (msg.episode, msg.tick) >= (self.episode, self.tick):
            self.episode, self.tick = msg.episode, msg.tick
        if self.clock is None:
            self.clock = (time.monotonic(), msg.tick)
        if isinstance(msg, Observation):
            self.obs[msg.agent] = msg.data
            self.observed.setdefault(msg.agent, set()).add(msg.tick)
            return
        self.acted.setdefault(msg.agent, set()).add(msg.tick)
        self.joint.setdefault(msg.tick, {})[msg.agent] = msg.data
        self.reported[msg.agent] += 1
        if msg.report:
            self.reports[msg.agent] = msg.report
        self.ages[msg.agent] = {peer: msg.tick - tick for peer, tick, _ in msg.heard}
        for _, src, reason, _ in msg.link_events:
            if reason in LOST:
                self.lost[(src, msg.agent)] += 1

    def late(self, agent: int) -> int:
        """Ticks before the current one that ``agent`` sensed but did not act in."""
        return len(self.observed.get(agent, set()) - self.acted.get(agent, set())
                   - {self.tick})

    def pace(self) -> str:
        """Ticks per second since the watcher joined, and an ETA when the run's world says
        how long an episode is."""
        if self.clock is None:
            return ""
        elapsed, ticks = time.monotonic() - self.clock[0], self.tick - self.clock[1]
        if elapsed <= 0 or ticks <= 0:
            return ""
        rate = ticks / elapsed
        cap = self._episode_ticks()
        eta = f", ETA {(cap - self.tick) / rate:.0f} s" if cap and cap > self.tick else ""
        return f"{rate:.0f} ticks/s{eta}"

    def plugin(self) -> Scenario | None:
        """The run's scenario, by its configured name (``module:attribute`` for a plug-in),
        once the run's configuration is known."""
        if self.info is None:
            return None
        try:
            return resolve(self.info.scenario)
        except ScenarioError:
            return None

    def _episode_ticks(self) -> int | None:
        """An episode's length in ticks: as the scenario says, else as the last one was."""
        plugin = self.plugin()
        if plugin is not None and plugin.episode_ticks is not None and self.info is not None:
            return plugin.episode_ticks(self.world_params(plugin))
        return self.played

    def rounds(self) -> list[dict[int, Payload]]:
        """The joint actions of every complete tick of the episode so far, in order."""
        n = self.info.n_agents if self.info is not None else 0
        return [self.joint[t] for t in sorted(self.joint) if len(self.joint[t]) == n]

    def world_params(self, plugin: Scenario) -> Any:
        """The run's world parameters, as ``plugin`` reads them."""
        assert self.info is not None
        return plugin.world_params.model_validate(self.info.world)

    def extra(self) -> list[str]:
        """The scenario's own lines: what the agents sense, and what the play adds up to."""
        plugin = self.plugin()
        lines = []
        if plugin is not None and plugin.status is not None and self.obs:
            lines.append(plugin.status(self.obs))
        if plugin is not None and plugin.joint_status is not None and self.info is not None:
            rounds = self.rounds()
            if rounds:
                lines.append(plugin.joint_status(self.world_params(plugin), rounds))
        return lines

    def refusals(self) -> list[str]:
        """What the run refused so far: the world's refusals by reason (with an example),
        the agents'."""
        lines = [f"the world refused {n} action(s): {reason}" + (
            f" (e.g. {self.examples[reason]})" if reason in self.examples else "")
            for reason, n in sorted(self.refused.items())]
        if self.refused_by_agents:
            lines.append("the agents refused (by the last episode's end): " + ", ".join(
                f"{reason} {n}" for reason, n in sorted(self.refused_by_agents.items())))
        return lines

    def line(self) -> str:
        """One line: episode, tick, the scenario's lines, what was refused, each agent's
        report."""
        parts = [f"{self.run} ep {self.episode} tick {self.tick:5d}", *self.extra(),
                 *self.refusals()]
        for i in sorted(self.reports):
            values = " ".join(f"{k}={_short(v)}" for k, v in self.reports[i].items())
            parts.append(f"agent {i}: {values}")
        return " | ".join(parts)

    def table(self) -> Any:
        """The view as a rich table."""
        from rich.table import Table

        pace = self.pace()
        title = f"run {self.run}: episode {self.episode}, tick {self.tick}" + (
            f" ({pace})" if pace else "")
        table = Table(title=title,
                      caption="\n".join([*self.extra(), *self.refusals()]) or None)
        keys = sorted({k for r in self.reports.values() for k in r})
        for name in ("agent", *keys, "ages of the others' states", "late",
                     "loss so far on its links"):
            table.add_column(name, justify="right" if name != "agent" else "left")
        for i in sorted(set(self.observed) | set(self.reports)):
            report = self.reports.get(i, {})
            ages = " ".join(f"{j}:{a}" for j, a in sorted(self.ages.get(i, {}).items()))
            seen = self.reported[i] or 1
            loss = " ".join(f"{src}:{100 * c / seen:.0f}%" for (src, dst), c in
                            sorted(self.lost.items()) if dst == i) or "0%"
            table.add_row(str(i), *(_short(report.get(k)) for k in keys), ages or "-",
                          str(self.late(i)), loss)
        return table


def _short(value: object) -> str:
    if value is None:
        return "-"
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def say_what_is_heard(endpoint: str, run: str, zenoh_config: Any) -> None:
    """Say, on stderr, what a watcher follows, and that a secured run's watcher hears
    nothing of ``*`` (its rights name one run)."""
    print(f"watching {endpoint} (run {run})", file=sys.stderr)
    if zenoh_config is not None and run == "*":
        print("with a Zenoh config (a secured run's credentials?) name the run: --run-id R; "
              "a watcher's rights are one run's, and every run ('*') is refused",
              file=sys.stderr)


def subscribe(t: Transport, run: str) -> tuple[Any, ...]:
    """What a watcher hears of ``run`` (``*``: every run on the endpoint): the world's
    messages, the agents' actions and link reports."""
    # Not the run's Keys: ``run`` may be ``*``.
    return (t.subscribe(f"{PREFIX}/{run}/world/**"),
            t.subscribe(f"{PREFIX}/{run}/agent/*/action", f"{PREFIX}/{run}/agent/*/links"))


def drain(subs: tuple[Any, ...], views: dict[str, RunView]) -> list[tuple[str, Shutdown]]:
    """Fold what has arrived into ``views`` (a new run gets its own); the runs that said
    they are over. A message that does not decode is dropped."""
    over = []
    for sub in subs:
        while (d := sub.get_nowait()) is not None:
            try:
                msg = decode_delivery(d)
            except MalformedMessage:
                continue
            run_id = d.key.split("/")[2]
            if isinstance(msg, Watched):
                views.setdefault(run_id, RunView(run_id)).take(msg)
            elif isinstance(msg, Shutdown):
                over.append((run_id, msg))
    return over


async def watch(endpoint: str, run: str, every_s: float, duration_s: float | None,
                zenoh_config: Any = None) -> int:
    """Show the run every ``every_s`` seconds until it shuts down: a live table in a
    terminal, a line per refresh otherwise."""
    session = SessionConfig(mode="client", connect=(endpoint,), config_file=zenoh_config)
    live = sys.stdout.isatty()
    async with ZenohTransport.open(session) as t:
        subs = subscribe(t, run)
        views: dict[str, RunView] = {}
        say_what_is_heard(endpoint, run, zenoh_config)
        if not live:
            return await _follow(views, subs, every_s, duration_s,
                                 lambda: [print(v.line(), flush=True) for _, v in
                                          sorted(views.items())])
        from rich.console import Group
        from rich.live import Live

        with Live(Group(), refresh_per_second=max(2.0, 1.0 / every_s)) as screen:
            return await _follow(views, subs, every_s, duration_s,
                                 lambda: screen.update(Group(*(v.table() for _, v in
                                                               sorted(views.items())))))


async def _follow(views: dict[str, RunView], subs: tuple[Any, ...], every_s: float,
                  duration_s: float | None, show: Any) -> int:
    """Fold what arrives into ``views`` and ``show()`` them every ``every_s``."""
    loop = asyncio.get_running_loop()
    stop_at = None if duration_s is None else loop.time() + duration_s
    while stop_at is None or loop.time() < stop_at:
        await asyncio.sleep(every_s)
        over = drain(subs, views)
        show()
        for run_id, msg in over:
            print(f"{run_id}: run over (complete={msg.complete})")
            return 0
    return 0
