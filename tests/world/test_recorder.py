"""The trace and the decisions: the lines the ``csv`` module would write, text fields
quoted where they need it."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np

from comms.messages import Action
from comms.payload import Field, Schema
from world.recorder import TraceWriter

NUMBERS = Schema("numbers", 1, obs={}, action={"a": Field("i")}, share={},
                 report={"r": Field("f")}, record={"x": Field("f")})
TEXTS = Schema("texts", 1, obs={}, action={"a": Field("i")}, share={},
               report={"note": Field("s")}, record={"x": Field("f"), "name": Field("s")})


def _action(schema: Schema, agent: int, report: dict[str, object]) -> Action:
    return Action(schema_name=schema.name, schema_version=1, episode=0, tick=3, agent=agent,
                  data={"a": agent}, report=report, heard=((1 - agent, 2, True),))


def _written(tmp_path: Path, schema: Schema, record: dict[str, np.ndarray],
             actions: list[Action | None]) -> tuple[str, str]:
    writer = TraceWriter(tmp_path / "trace.csv", schema, 2, 0.1)
    writer.log_decisions(tmp_path / "decisions.csv")
    writer.write_tick(0, 3, record, actions, [a is None for a in actions])
    writer.close()
    return ((tmp_path / "trace.csv").read_text(), (tmp_path / "decisions.csv").read_text())


def _as_csv_writes(text: str) -> str:
    """``text`` read as CSV and written again by the ``csv`` module."""
    out = io.StringIO()
    csv.writer(out, lineterminator="\n").writerows(csv.reader(io.StringIO(text)))
    return out.getvalue()


def test_numeric_rows_are_the_csv_module_s(tmp_path: Path) -> None:
    trace, decisions = _written(tmp_path, NUMBERS, {"x": np.array([0.1, -2.5e-7])},
                                [_action(NUMBERS, 0, {"r": 1.25}), None])
    assert trace == _as_csv_writes(trace) and decisions == _as_csv_writes(decisions)
    rows = list(csv.DictReader(io.StringIO(trace)))
    assert [r["x"] for r in rows] == ["0.1", "-2.5e-07"]
    assert (rows[0]["late"], rows[0]["r"], rows[0]["age_1"], rows[1]["late"]) == ("0", "1.25",
                                                                                  "1", "1")
    decided = next(csv.DictReader(io.StringIO(decisions)))
    assert (decided["heard_1"], decided["forecast_1"], decided["heard_0"]) == ("2", "1", "")


def test_text_that_needs_quoting_is_quoted(tmp_path: Path) -> None:
    note = 'a, "b"\nc'
    trace, decisions = _written(tmp_path, TEXTS, {"x": np.array([1.0, 2.0]),
                                                  "name": np.array(["p,q", "r"])},
                                [_action(TEXTS, 0, {"note": note}),
                                 _action(TEXTS, 1, {"note": "plain"})])
    rows = list(csv.DictReader(io.StringIO(trace)))
    assert [(r["name"], r["note"]) for r in rows] == [("p,q", note), ("r", "plain")]
    assert [r["note"] for r in csv.DictReader(io.StringIO(decisions))] == [note, "plain"]


def test_the_cells_per_agent_are_the_csv_module_s(tmp_path: Path) -> None:
    """64 agents, an action that heard 2 of them: its ages, ticks heard and forecasts (a
    row's last cell, joined) as the csv module writes them, each in its column."""
    writer = TraceWriter(tmp_path / "trace.csv", NUMBERS, 64, 0.1)
    writer.log_decisions(tmp_path / "decisions.csv")
    action = Action(schema_name="numbers", schema_version=1, episode=0, tick=3, agent=5,
                    data={"a": 1}, report={"r": 0.5}, heard=((9, 2, True), (2, 3, False)))
    writer.write_tick(0, 3, {"x": np.zeros(64)}, [action] + [None] * 63, [False] + [True] * 63)
    writer.close()
    trace = (tmp_path / "trace.csv").read_text()
    decisions = (tmp_path / "decisions.csv").read_text()
    assert trace == _as_csv_writes(trace) and decisions == _as_csv_writes(decisions)
    row = next(csv.DictReader(io.StringIO(trace)))
    ages = [row[f"age_{j}"] for j in range(64)]
    assert ages == ["-1", "-1", "0", "-1", "-1", "0", "-1", "-1", "-1", "1"] + ["-1"] * 54
    decided = next(csv.DictReader(io.StringIO(decisions)))
    assert [decided[f"heard_{j}"] for j in (2, 5, 9, 10)] == ["3", "", "2", "-1"]
    assert [decided[f"forecast_{j}"] for j in (2, 5, 9, 10)] == ["0", "", "1", "0"]
