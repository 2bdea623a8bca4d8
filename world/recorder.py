"""The world process's trace: one CSV row per (episode, tick, agent), flushed as it goes.

Floats are written with ``repr`` (the shortest text that reads back to the same float64),
so a trace read back equals the run bit for bit. Derived quantities (miss distance, range
gate, FOV) are not recorded: they are recomputed from these raw values when read.
"""

from __future__ import annotations

import csv
import os
from pathlib import Path
from typing import IO, Any

from world.dynamics import WorldState

TRACE_COLUMNS: tuple[str, ...] = (
    "episode", "tick", "agent", "ship_x", "ship_y", "honeypot_x", "honeypot_y", "ft_x", "ft_y",
    "ft_heading", "attacker_x", "attacker_y", "gamma", "los", "action", "late", "reward",
    "max_regret", "fallback", "stale_peers", "ages",
)
LINK_COLUMNS: tuple[str, ...] = (
    "episode", "tick", "src", "dst", "msg_tick", "reason", "delay_ticks",
)


class TraceWriter:
    """Appends rows to ``trace.csv`` and flushes after every tick.

    A run that is killed leaves every tick written before the kill readable; the file is
    only ever appended to, and a partial last line is dropped when read.
    """

    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self._fh: IO[str] | None = path.open("w", encoding="utf-8", newline="")
        self._csv = csv.writer(self._fh, lineterminator="\n")
        self._csv.writerow(TRACE_COLUMNS)
        self.rows = 0
        self._links_fh: IO[str] | None = None
        self._links: Any = None

    def log_links(self, path: Path) -> None:
        """Also log every dropped, delayed or duplicated message to ``path``."""
        self._links_fh = path.open("w", encoding="utf-8", newline="")
        self._links = csv.writer(self._links_fh, lineterminator="\n")
        self._links.writerow(LINK_COLUMNS)

    def write_tick(
        self,
        episode: int,
        state: WorldState,
        actions: list[Any],
        late: list[bool],
    ) -> None:
        """Write tick ``state.tick`` of batch row 0, one row per agent.

        Args:
            episode: the episode number.
            state: the world state at this tick (batch of one).
            actions: per agent, the :class:`~comms.messages.Action` received, or None.
            late: per agent, whether its action missed the deadline.
        """
        assert self._fh is not None, "trace already closed"
        ship = state.ship[0].tolist()
        hp = state.honeypot[0].tolist()
        ft = state.ft[0].tolist()
        att = state.attacker[0].tolist()
        heading = state.ft_heading[0].tolist()
        gamma = state.gamma[0].tolist()
        los = state.los[0].tolist()
        for i, act in enumerate(actions):
            self._csv.writerow((
                episode, state.tick, i, repr(ship[0]), repr(ship[1]), repr(hp[0]), repr(hp[1]),
                repr(ft[i][0]), repr(ft[i][1]), heading[i], repr(att[i][0]), repr(att[i][1]),
                repr(gamma[i]), repr(los[i]),
                -1 if act is None else act.heading, int(late[i]),
                "" if act is None or act.reward is None else repr(act.reward),
                "" if act is None or act.max_regret is None else repr(act.max_regret),
                0 if act is None else int(act.fallback),
                0 if act is None else act.stale_peers,
                "" if act is None else ";".join(map(str, act.ages)),
            ))
            if act is not None and act.link_events and self._links is not None:
                for msg_tick, src, reason, delay in act.link_events:
                    self._links.writerow((episode, state.tick, src, i, msg_tick, reason, delay))
        self.rows += len(actions)
        self._fh.flush()
        if self._links_fh is not None:
            self._links_fh.flush()

    def close(self) -> None:
        """Flush to disk and close."""
        for fh in (self._fh, self._links_fh):
            if fh is not None:
                fh.flush()
                os.fsync(fh.fileno())
                fh.close()
        self._fh = self._links_fh = None
