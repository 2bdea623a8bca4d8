"""``decoynet dashboard``: a run live in a web browser, from any machine that reaches its
endpoint.

A Bokeh server (its scripts and styles ship inside its package: the page needs no network)
whose pages follow the runs on one endpoint the way ``decoynet watch`` does, as any Zenoh
client (a secured run's watcher credentials are enough). Ten times a second the page shows,
without reloading: the run, episode, tick, ticks per second and ETA; each agent's reports
as time series; the network as two N × N pictures, the loss so far of each link and the
age of what each agent last heard of each other; late actions and outages as they happen;
and what the scenario draws of itself (:attr:`Scenario.scene`: the honeypot's plan view of
the HVA, the honeypot, the false targets and the attackers with their trails; a matrix
game's CCE and CE gaps). When the run ends the last state stays; when a new run starts on
the same endpoint the page follows it.

:class:`Follower` folds the messages into views and samples them (no Bokeh: tested without
a browser); :mod:`experiments.dashboard_page` draws a page from a follower; :func:`serve`
runs both on one event loop.
"""

from __future__ import annotations

import asyncio
import math
import sys
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from comms.session import SessionConfig
from comms.zenoh_transport import ZenohTransport
from experiments.scenarios import Scene
from experiments.watch import RunView, drain, say_what_is_heard, subscribe

#: How often the follower folds what arrived and the pages redraw: 10 updates a second.
REFRESH_S = 0.1
#: Samples kept per run (five minutes at 10 a second): what a page opened late still shows.
HISTORY = 3000
#: Events kept for the page's log.
EVENTS = 12
#: Ticks without news of a peer after which an agent's link to it counts as an outage.
OUTAGE_TICKS = 10


@dataclass(frozen=True)
class Sample:
    """One moment of a run, as the page draws it."""

    seq: int
    episode: int
    tick: int
    reports: Mapping[int, Mapping[str, float]]  # each agent's numeric report values
    scene: Scene | None


@dataclass
class Followed:
    """One run on the endpoint: its view, its samples, what happened in it."""

    view: RunView
    samples: deque[Sample] = field(default_factory=lambda: deque(maxlen=HISTORY))
    events: deque[str] = field(default_factory=lambda: deque(maxlen=EVENTS))
    late: dict[int, int] = field(default_factory=dict)
    outages: set[tuple[int, int]] = field(default_factory=set)  # (agent, peer) unheard
    over: str = ""
    status: list[str] = field(default_factory=list)  # status_lines, as of the last fold


class Follower:
    """The runs on one endpoint, sampled every :data:`REFRESH_S`; the newest run is the
    one the pages show."""

    def __init__(self) -> None:
        self.views: dict[str, RunView] = {}
        self.runs: dict[str, Followed] = {}
        self.current: str | None = None
        self._seq = 0

    def fold(self, subs: tuple[Any, ...]) -> None:
        """Fold what arrived on ``subs`` and take one sample of each run that moved."""
        over = drain(subs, self.views)
        for run_id, view in self.views.items():
            if run_id not in self.runs:
                self.runs[run_id] = Followed(view)
                self.current = run_id  # a new run on the endpoint: follow it
            self._sample(self.runs[run_id])
        for run_id, msg in over:
            if run_id in self.runs:
                self.runs[run_id].over = "complete" if msg.complete else "interrupted"
        if self.current is not None:  # once here, not in every open page
            run = self.runs[self.current]
            run.status = status_lines(run)

    def _sample(self, run: Followed) -> None:
        view = run.view
        last = run.samples[-1] if run.samples else None
        if last is not None and (last.episode, last.tick) == (view.episode, view.tick):
            return
        self._seq += 1
        reports = {i: {k: float(v) for k, v in r.items() if _number(v)}
                   for i, r in view.reports.items()}
        run.samples.append(Sample(self._seq, view.episode, view.tick, reports, _scene(view)))
        self._note_events(run)

    def _note_events(self, run: Followed) -> None:
        """Late actions and outages as they start and end, into the run's log."""
        view = run.view
        at = f"ep {view.episode} tick {view.tick}"
        for agent in sorted(view.observed):
            late = view.late(agent)
            if _order(late) > _order(run.late.get(agent, 0)):  # the 1st, 10th, 100th …
                run.events.append(f"{at}: agent {agent} late ({late} so far this episode)")
            run.late[agent] = late
        unheard = {(a, p) for a, ages in view.ages.items() for p, age in ages.items()
                   if age >= OUTAGE_TICKS}
        for agent, peer in sorted(unheard - run.outages):
            run.events.append(f"{at}: outage, agent {agent} has not heard agent {peer} for "
                              f"{view.ages[agent][peer]} ticks")
        for agent, peer in sorted(run.outages - unheard):
            run.events.append(f"{at}: agent {agent} hears agent {peer} again")
        run.outages = unheard


def _order(count: int) -> int:
    """0 for none, then 1 + the decimal order of magnitude: a log line per order."""
    return 0 if count <= 0 else 1 + int(math.log10(count))


def _number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(
        value)


def _scene(view: RunView) -> Scene | None:
    """What the run's scenario draws of this moment (None: it draws nothing)."""
    plugin = view.plugin()
    if plugin is None or plugin.scene is None or view.info is None or not view.obs:
        return None
    return plugin.scene(view.world_params(plugin), view.obs, view.rounds())


def loss_matrix(view: RunView) -> np.ndarray:
    """``[dst, src]``: the fraction of ``src``'s messages lost on their way to ``dst`` so
    far (NaN on the diagonal and before ``dst`` acted)."""
    n = view.info.n_agents if view.info is not None else 0
    out = np.full((n, n), np.nan)
    for dst in range(n):
        seen = view.reported[dst]
        if seen:
            out[dst] = [np.nan if src == dst else view.lost[(src, dst)] / seen
                        for src in range(n)]
    return out


def age_matrix(view: RunView) -> np.ndarray:
    """``[agent, peer]``: the age in ticks of what ``agent`` last heard of ``peer``."""
    n = view.info.n_agents if view.info is not None else 0
    out = np.full((n, n), np.nan)
    for agent, ages in view.ages.items():
        for peer, age in ages.items():
            if agent < n and peer < n:
                out[agent, peer] = age
    return out


def status_lines(run: Followed) -> list[str]:
    """The page's header: where the run is, how fast, what went wrong so far."""
    view = run.view
    pace = "" if run.over else view.pace()
    late = sum(run.late.values())
    return [f"run {view.run}: episode {view.episode}, tick {view.tick}"
            + (f" ({pace})" if pace else "") + (f", over ({run.over})" if run.over else ""),
            f"late actions this episode: {late}" + (" (" + ", ".join(
                f"agent {a}: {n}" for a, n in sorted(run.late.items()) if n) + ")" if late
                else ""),
            f"outages now: {len(run.outages)}" + (" (agent ← the peer it hears nothing of: "
                                                 + " ".join(f"{a}←{p}" for a, p in
                                                            sorted(run.outages)) + ")"
                                                 if run.outages else ""),
            *view.extra(), *view.refusals()]


async def serve(endpoint: str, host: str, port: int, zenoh_config: Any = None,
                run: str = "*", duration_s: float | None = None) -> int:
    """Follow the runs on ``endpoint`` and serve their page at ``http://host:port/`` until
    interrupted (or for ``duration_s``)."""
    from experiments.dashboard_page import start_server

    session = SessionConfig(mode="client", connect=(endpoint,), config_file=zenoh_config)
    follower = Follower()
    async with ZenohTransport.open(session) as t:
        subs = subscribe(t, run)
        server = start_server(follower, host, port)
        say_what_is_heard(endpoint, run, zenoh_config)
        print(f"the dashboard is at http://{host}:{port}/", file=sys.stderr, flush=True)
        loop = asyncio.get_running_loop()
        stop_at = None if duration_s is None else loop.time() + duration_s
        try:
            while stop_at is None or loop.time() < stop_at:
                await asyncio.sleep(REFRESH_S)
                follower.fold(subs)
        finally:
            server.stop()
    return 0
