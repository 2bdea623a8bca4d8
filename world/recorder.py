"""The world process's records, flushed as they go.

``trace.csv``: one row per (episode, tick, agent). The columns come from the scenario's
schema: ``episode, tick, time_s, agent``, what the world records per agent
(``schema.record``), ``late``, the action's fields (``action_<name>``), what the agent
reports (``schema.report``), ``stale_peers`` and the age in ticks of the freshest share heard
from each agent (``age_<j>``: 0 for itself, -1 never heard, empty when the network is ideal
or the agent was late). Floats are written with ``repr`` (the shortest text that reads back
to the same float64), so a trace read back equals the run bit for bit.

``decisions.csv``: one row per action the world received, in time or late (the replay's
record, :data:`decision_columns`): which share of each peer the agent acted on, and whether
its process had just (re)joined the run.
"""

from __future__ import annotations

import csv
import io
import os
import re
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

from comms.errors import DecoynetError
from comms.messages import Action
from comms.payload import Schema


class ColumnClash(DecoynetError, ValueError):
    """Two of a trace's columns would have the same name."""

LINK_COLUMNS: tuple[str, ...] = (
    "episode", "tick", "src", "dst", "msg_tick", "reason", "delay_ticks",
)


def output_columns(schema: Schema) -> tuple[str, ...]:
    """The columns of what an agent decided: its action's fields, then its report's."""
    return (*(f"action_{k}" for k in schema.action), *schema.report)


def output_cells(schema: Schema, action: Action) -> list[str]:
    """``action``'s data and report as trace text, in :func:`output_columns` order (empty
    for a field it lacks)."""
    data, report = action.data, action.report
    out = [cell(data[k]) if k in data else "" for k in schema.action]
    if schema.report:
        out += [cell(report[k]) if k in report else "" for k in schema.report]
    return out


#: The columns of ``decisions.csv`` before the action's: see :func:`decision_columns`.
DECISION_HEAD: tuple[str, ...] = (
    "episode", "tick", "agent", "on_time", "joined", "checkpoint_tick", "stale_peers")


def decision_columns(schema: Schema, n_agents: int) -> tuple[str, ...]:
    """The header of ``decisions.csv``: per action, whether it came in time (``on_time``),
    whether it is the first of a process that (re)joined (``joined``), the tick of the
    checkpoint it resumed from (``checkpoint_tick``, -1: none), ``stale_peers``, what it
    decided (:func:`output_columns`), and per agent ``j`` the tick of ``j``'s share it acted
    on (``heard_<j>``: -1 never heard, empty for itself) and whether that share was ``j``'s
    forecast (``forecast_<j>``)."""
    return (*DECISION_HEAD, *output_columns(schema),
            *(f"heard_{j}" for j in range(n_agents)),
            *(f"forecast_{j}" for j in range(n_agents)))


def ages_of(action: Action, n_agents: int) -> str:
    """Per agent, how many ticks old the share ``action`` was taken on is (0: its own
    agent, -1: never heard), as trace text: the cells joined (a row's last cell)."""
    out = ["-1"] * n_agents
    out[action.agent] = "0"
    now, age, text = action.tick, None, ""
    for peer, tick, _ in action.heard:  # most shares of a tick are as old: said once each
        if now - tick != age:
            age = now - tick
            text = str(age)
        out[peer] = text
    return ",".join(out)


def heard_of(action: Action, n_agents: int) -> str:
    """Per agent, the tick of the share ``action`` was taken on (-1: never heard, empty:
    its own agent), then whether it was that agent's forecast, as the text of
    ``decisions.csv``: the cells joined (a row's last cell)."""
    heard = ["-1"] * n_agents
    forecast = ["0"] * n_agents
    me = action.agent
    heard[me] = forecast[me] = ""
    last, text = None, ""
    for peer, tick, said_ahead in action.heard:  # most of the same tick: said once each
        if tick != last:
            last, text = tick, str(tick)
        heard[peer] = text
        if said_ahead:
            forecast[peer] = "1"
    return f"{','.join(heard)},{','.join(forecast)}"


def decision_row(action: Action, on_time: bool, cells: list[str], heard: str) -> list[str]:
    """``action``'s row of ``decisions.csv`` as text (``cells``: its
    :func:`output_cells`; ``heard``: its :func:`heard_of`, the row's last cell)."""
    return [str(action.episode), str(action.tick), str(action.agent), "1" if on_time else "0",
            "1" if action.joined else "0", str(action.checkpoint_tick),
            str(action.stale_peers), *cells, heard]


def snapshot(record: Mapping[str, Any]) -> dict[str, NDArray[np.generic]]:
    """A world's record of a tick, its columns copied (a world may step its arrays in
    place, and the trace writes the tick later)."""
    return {k: np.array(v) for k, v in record.items()}


#: What makes a CSV cell need quoting (the ``csv`` module's minimal quoting).
_QUOTED = re.compile(r'[,"\r\n]')


def _lines(rows: list[list[str]], texts: bool) -> str:
    """Rows of text cells as CSV lines, the last cell of each the text of its cells per
    agent (:func:`ages_of`, :func:`heard_of`: joined already, numbers, never quoted).
    Joined as they are unless one may hold a cell that needs quoting (``texts``: its schema
    has text fields) and does, then by the ``csv`` writer. The same lines either way (the
    writer quotes only such cells); rows of many cells joined 4 times faster."""
    if texts and any(_QUOTED.search(c) for row in rows for c in row[:-1]):
        out = io.StringIO()
        writer = csv.writer(out, lineterminator="\n")
        for row in rows:
            writer.writerow(row[:-1])
            out.seek(out.tell() - 1)  # over the line's end: its last cell follows
            out.write(f",{row[-1]}\n")
        return out.getvalue()
    return "".join([",".join(row) + "\n" for row in rows])


def trace_columns(schema: Schema, n_agents: int) -> tuple[str, ...]:
    """The header of a trace of ``schema`` with ``n_agents`` agents.

    Raises:
        ColumnClash: a field of the scenario's record, action or report would take the name
            of another column (its own or the runtime's), here or in ``decisions.csv``.
    """
    columns = ("episode", "tick", "time_s", "agent", *schema.record, "late",
               *output_columns(schema), "stale_peers",
               *(f"age_{j}" for j in range(n_agents)))
    for header, name in ((columns, "trace.csv"),
                         (decision_columns(schema, n_agents), "decisions.csv")):
        twice = sorted({c for c in header if header.count(c) > 1})
        if twice:
            raise ColumnClash(f"schema {schema.name!r}: {name} would have the columns {twice} "
                              f"twice (a record or report field of the same name as another, "
                              f"or as one of the runtime's: {', '.join(DECISION_HEAD)}, "
                              f"time_s, late, age_<j>, heard_<j>, forecast_<j>); rename it")
    return columns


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


#: How often, at most, the records are written to the files (seconds): the ticks wait,
#: as the world gave them, until the first tick that comes this long after the last
#: flush, and are then made text, written and flushed together (every tick of a real-time
#: run at speed-up 1; a lock-step run's in blocks of a few dozen ticks: made text in one
#: go, the formatting runs warm, not once a tick between the world's other work).
FLUSH_EVERY_S = 0.05

#: What waits to be written: a tick (as :meth:`TraceWriter.write_tick` takes it), or an
#: action that missed its tick.
_Waiting = tuple[int, int, dict[str, NDArray[np.generic]], Sequence[Action | None],
                 Sequence[bool]] | Action


class TraceWriter:
    """Appends rows to ``trace.csv``, written and flushed every :data:`FLUSH_EVERY_S` at
    most.

    A run that is killed leaves every tick written up to the last flush before the kill
    readable; the file is only ever appended to, and a partial last line is dropped when
    read.
    """

    def __init__(self, path: Path, schema: Schema, n_agents: int, dt_s: float,
                 ages: bool = True) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self.dt_s = dt_s
        self.schema = schema
        self.n_agents = n_agents
        self.ages = ages
        header = trace_columns(schema, n_agents)  # refused before a file is opened
        self._fh: IO[str] | None = path.open("w", encoding="utf-8", newline="")
        csv.writer(self._fh, lineterminator="\n").writerow(header)
        self._waiting: list[_Waiting] = []  # in the order given, until the next flush
        self._flush_at = 0.0  # time.monotonic() of the next flush
        self._blank_ages = ",".join([""] * n_agents)
        self._ids = [str(i) for i in range(n_agents)]
        # Whether a cell may need quoting: only a scenario's text fields can.
        self._texts = any(f.kind == "s" for fields in (schema.record, schema.action,
                                                       schema.report) for f in fields.values())
        self._blank_tail = [""] * (len(schema.action) + len(schema.report)) + [
            "0", self._blank_ages]
        self._links_fh: IO[str] | None = None
        self._links: Any = None
        self._decisions_fh: IO[str] | None = None
        # episode → the actions recorded, each as tick * n_agents + agent
        self._decided: dict[int, set[int]] = {}

    def log_links(self, path: Path) -> None:
        """Also log every dropped, delayed or duplicated message to ``path``."""
        self._links_fh = path.open("w", encoding="utf-8", newline="")
        self._links = csv.writer(self._links_fh, lineterminator="\n")
        self._links.writerow(LINK_COLUMNS)

    def log_decisions(self, path: Path) -> None:
        """Also record every action's :func:`decision_row` in ``path``."""
        self._decisions_fh = path.open("w", encoding="utf-8", newline="")
        csv.writer(self._decisions_fh, lineterminator="\n").writerow(
            decision_columns(self.schema, self.n_agents))

    def write_late(self, action: Action) -> None:
        """An action that missed its tick (once, however often it arrives; written with
        the next tick)."""
        if self._decisions_fh is not None:
            self._waiting.append(action)

    def _decision(self, action: Action, on_time: bool, cells: list[str]) -> list[str] | None:
        """``action``'s row of ``decisions.csv``, or None when its decisions are not
        recorded or it is recorded already."""
        if self._decisions_fh is None:
            return None
        decided = self._decided.get(action.episode)
        if decided is None:
            decided = self._decided[action.episode] = set()
        which = action.tick * self.n_agents + action.agent
        if which in decided:
            return None
        decided.add(which)
        return decision_row(action, on_time, cells, heard_of(action, self.n_agents))

    def write_tick(self, episode: int, tick: int, record: dict[str, NDArray[np.generic]],
                   actions: Sequence[Action | None], late: Sequence[bool]) -> None:
        """One tick, one row per agent (and its decisions), written with the ticks before
        it at the next flush (:data:`FLUSH_EVERY_S`). What it is given must not change.

        Args:
            episode: the episode number.
            tick: the tick.
            record: the world's columns at this tick, one value per agent.
            actions: per agent, the action received, or None.
            late: per agent, whether its action missed the deadline.
        """
        if self._fh is None:
            raise ValueError(f"{self.path}: trace already closed")
        self._waiting.append((episode, tick, record, actions, late))
        now = time.monotonic()
        if now >= self._flush_at:
            self._flush_at = now + FLUSH_EVERY_S
            self._write_waiting()
            for fh in (self._fh, self._links_fh, self._decisions_fh):
                if fh is not None:
                    fh.flush()

    def _write_waiting(self) -> None:
        """Write what waits, in order, each file at once."""
        rows: list[list[str]] = []
        decisions: list[list[str]] = []
        for item in self._waiting:
            if isinstance(item, Action):
                row = self._decision(item, False, output_cells(self.schema, item))
                if row is not None:
                    decisions.append(row)
            else:
                self._tick_rows(*item, rows, decisions)
        self._waiting = []
        if rows and self._fh is not None:
            self._fh.write(_lines(rows, self._texts))
        if decisions and self._decisions_fh is not None:
            self._decisions_fh.write(_lines(decisions, self._texts))

    def _tick_rows(self, episode: int, tick: int, record: dict[str, NDArray[np.generic]],
                   actions: Sequence[Action | None], late: Sequence[bool],
                   rows: list[list[str]], decisions: list[list[str]]) -> None:
        """Add a tick's rows of the trace and of ``decisions.csv``; log its link events."""
        if tick == 0:  # an action is never more than an episode late
            self._decided = {e: d for e, d in self._decided.items() if e >= episode - 1}
        columns = [_texts(record[k]) for k in self.schema.record]
        recorded = list(zip(*columns, strict=True)) if columns else [()] * len(actions)
        head = (str(episode), str(tick), repr(round(tick * self.dt_s, 10)))  # as series.csv
        ids, ages, n = self._ids, self.ages, self.n_agents
        for i, act in enumerate(actions):
            row = [*head, ids[i], *recorded[i], "1" if late[i] else "0"]
            if act is None:
                row += self._blank_tail
                rows.append(row)
                continue
            cells = output_cells(self.schema, act)
            row += cells
            row.append(str(act.stale_peers))
            row.append(ages_of(act, n) if ages else self._blank_ages)
            rows.append(row)
            decided = self._decision(act, True, cells)
            if decided is not None:
                decisions.append(decided)
            if act.link_events and self._links is not None:
                self._links.writerows((episode, tick, src, i, msg_tick, reason, delay)
                                      for msg_tick, src, reason, delay in act.link_events)

    def close(self) -> None:
        """Write what waits, flush to disk and close."""
        if self._fh is not None:
            self._write_waiting()
        for fh in (self._fh, self._links_fh, self._decisions_fh):
            if fh is not None:
                fh.flush()
                os.fsync(fh.fileno())
                fh.close()
        self._fh = self._links_fh = self._decisions_fh = None
