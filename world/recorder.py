"""The world process's trace: one CSV row per (episode, tick, agent), flushed as it goes.

The columns come from the scenario's schema: ``episode, tick, time_s, agent``, what the world
records per agent (``schema.record``), ``late``, the action's fields (``action_<name>``),
what the agent reports (``schema.report``), ``stale_peers`` and the age in ticks of the
freshest share heard from each agent (``age_<j>``: 0 for itself, -1 never heard, empty when
the network is ideal or the agent was late). Floats are written with ``repr`` (the
shortest text that reads back to the same float64), so a trace read back equals the run
bit for bit.
"""

from __future__ import annotations

import csv
import os
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

from comms.messages import Action
from comms.payload import Schema

LINK_COLUMNS: tuple[str, ...] = (
    "episode", "tick", "src", "dst", "msg_tick", "reason", "delay_ticks",
)


def trace_columns(schema: Schema, n_agents: int) -> tuple[str, ...]:
    """The header of a trace of ``schema`` with ``n_agents`` agents."""
    return ("episode", "tick", "time_s", "agent", *schema.record, "late",
            *(f"action_{k}" for k in schema.action), *schema.report, "stale_peers",
            *(f"age_{j}" for j in range(n_agents)))


def cell(value: Any) -> str:
    """A value as trace text: floats exactly (``repr``), booleans as 0/1, arrays
    space-separated."""
    t = type(value)
    if t is float:
        return repr(value)
    if t is int or t is str:
        return str(value)
    if isinstance(value, bool | np.bool_):
        return str(int(value))
    if isinstance(value, float | np.floating):
        return repr(float(value))
    if isinstance(value, np.ndarray):
        return " ".join(cell(v) for v in value.ravel().tolist())
    return str(value)


def _texts(column: NDArray[np.generic]) -> list[str]:
    """A record column as trace text, one entry per agent."""
    values = np.asarray(column)
    if values.dtype.kind == "f":
        return list(map(repr, values.tolist()))
    if values.dtype.kind == "b":
        return [str(int(v)) for v in values.tolist()]
    return [cell(v) for v in values.tolist()]


class TraceWriter:
    """Appends rows to ``trace.csv`` and flushes after every tick.

    A run that is killed leaves every tick written before the kill readable; the file is
    only ever appended to, and a partial last line is dropped when read.
    """

    def __init__(self, path: Path, schema: Schema, n_agents: int, dt_s: float) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self.dt_s = dt_s
        self.schema = schema
        self.n_agents = n_agents
        self._fh: IO[str] | None = path.open("w", encoding="utf-8", newline="")
        self._csv = csv.writer(self._fh, lineterminator="\n")
        self._csv.writerow(trace_columns(schema, n_agents))
        self.rows = 0
        self._blank_ages = [""] * n_agents
        self._blank_tail = [""] * (len(schema.action) + len(schema.report)) + [
            0, *self._blank_ages]
        self._links_fh: IO[str] | None = None
        self._links: Any = None

    def log_links(self, path: Path) -> None:
        """Also log every dropped, delayed or duplicated message to ``path``."""
        self._links_fh = path.open("w", encoding="utf-8", newline="")
        self._links = csv.writer(self._links_fh, lineterminator="\n")
        self._links.writerow(LINK_COLUMNS)

    def write_tick(self, episode: int, tick: int, record: dict[str, NDArray[np.generic]],
                   actions: Sequence[Action | None], late: Sequence[bool]) -> None:
        """Write one tick, one row per agent.

        Args:
            episode: the episode number.
            tick: the tick.
            record: the world's columns at this tick, one value per agent.
            actions: per agent, the action received, or None.
            late: per agent, whether its action missed the deadline.
        """
        if self._fh is None:
            raise ValueError(f"{self.path}: trace already closed")
        columns = [_texts(record[k]) for k in self.schema.record]
        per_agent = zip(*columns, strict=True) if columns else ([] for _ in actions)
        time_s = repr(round(tick * self.dt_s, 10))  # as series.csv writes it
        rows = [[episode, tick, time_s, i, *values] for i, values in enumerate(per_agent)]
        for i, (row, act) in enumerate(zip(rows, actions, strict=True)):
            row.append(int(late[i]))
            if act is None:
                row += self._blank_tail
                continue
            data, report = act.data, act.report
            row += [cell(data[k]) if k in data else "" for k in self.schema.action]
            row += [cell(report[k]) if k in report else "" for k in self.schema.report]
            row.append(act.stale_peers)
            row += act.ages or self._blank_ages
            if act.link_events and self._links is not None:
                for msg_tick, src, reason, delay in act.link_events:
                    self._links.writerow((episode, tick, src, i, msg_tick, reason, delay))
        self._csv.writerows(rows)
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
