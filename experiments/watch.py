"""``decoynet watch``: a live view of a run, from any machine that reaches its endpoint.

It shows, for any scenario, the episode and tick and each agent's latest report (what its
learner says of the last step); for a built-in scenario, also its own status line (the
honeypot's: miss distances, FT separation, distance to the honeypot).
"""

from __future__ import annotations

import asyncio
import sys
from collections.abc import Callable
from dataclasses import dataclass, field

from comms.codec import decode
from comms.errors import MalformedMessage
from comms.keys import PREFIX
from comms.messages import Action, Observation, Shutdown
from comms.payload import Payload
from comms.session import SessionConfig
from comms.zenoh_transport import ZenohTransport
from experiments.scenarios import BUILTIN, ScenarioError, resolve


@dataclass
class RunView:
    """What a watcher knows of one run."""

    run: str
    episode: int = 0
    tick: int = 0
    schema: str = ""
    obs: dict[int, Payload] = field(default_factory=dict)
    reports: dict[int, Payload] = field(default_factory=dict)

    def take(self, msg: Observation | Action) -> None:
        """Fold one observation or action into the view."""
        if (msg.episode, msg.tick) >= (self.episode, self.tick):
            self.episode, self.tick = msg.episode, msg.tick
        self.schema = msg.schema_name
        if isinstance(msg, Observation):
            self.obs[msg.agent] = msg.data
        elif msg.report:
            self.reports[msg.agent] = msg.report

    def line(self) -> str:
        """One line: episode, tick, the scenario's status, each agent's report."""
        parts = [f"{self.run} ep {self.episode} tick {self.tick:5d}"]
        status = _status(self.schema)
        if status is not None and self.obs:
            parts.append(status(self.obs))
        for i in sorted(self.reports):
            values = " ".join(f"{k}={_short(v)}" for k, v in self.reports[i].items())
            parts.append(f"agent {i}: {values}")
        return " | ".join(parts)


def _status(schema: str) -> Callable[[dict[int, Payload]], str] | None:
    if schema not in BUILTIN:
        return None
    try:
        return resolve(schema).status
    except ScenarioError:
        return None


def _short(value: object) -> str:
    return f"{value:.1f}" if isinstance(value, float) else str(value)


async def watch(endpoint: str, run: str, every_s: float, duration_s: float | None) -> int:
    """Print a status line every ``every_s`` seconds until the run shuts down."""
    session = SessionConfig(mode="client", connect=(endpoint,))
    async with ZenohTransport.open(session) as t:
        world = t.subscribe(f"{PREFIX}/{run}/world/**")
        actions = t.subscribe(f"{PREFIX}/{run}/agent/*/action")
        views: dict[str, RunView] = {}
        loop = asyncio.get_running_loop()
        stop_at = None if duration_s is None else loop.time() + duration_s
        print(f"watching {endpoint} (run {run})", file=sys.stderr)
        while stop_at is None or loop.time() < stop_at:
            await asyncio.sleep(every_s)
            for sub in (world, actions):
                while (d := sub.get_nowait()) is not None:
                    try:
                        msg = decode(d.payload, d.key)
                    except MalformedMessage:
                        continue
                    run_id = d.key.split("/")[2]
                    if isinstance(msg, Observation | Action):
                        views.setdefault(run_id, RunView(run_id)).take(msg)
                    elif isinstance(msg, Shutdown):
                        print(f"{run_id}: run over (complete={msg.complete})")
                        return 0
            for run_id in sorted(views):
                print(views[run_id].line(), flush=True)
    return 0
