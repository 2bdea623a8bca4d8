"""Writing results to files that pandas opens: CSV tables and JSON, written atomically.

A file is first written beside its destination and renamed into place, so a crash never
leaves a half-written file that looks whole.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import tempfile
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from experiments.inprocess import Trace

TRACE_COLUMNS: tuple[str, ...] = (
    "tick", "time_s", "agent", "ship_x", "ship_y", "honeypot_x", "honeypot_y", "ft_x", "ft_y",
    "ft_heading_deg", "decoy_x", "decoy_y", "attacker_x", "attacker_y", "attacker_heading_deg",
    "miss_m", "gate_m", "in_fov", "passed", "reward", "max_regret", "fallback",
)


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and an atomic rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _json_safe(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_json(path: Path, document: Any) -> None:
    """Write a JSON document atomically (NaN and infinities become null)."""
    write_atomic(path, json.dumps(_json_safe(document), indent=2, allow_nan=False) + "\n")


def csv_text(columns: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    """A CSV document with a header row."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    writer.writerows(rows)
    return buf.getvalue()


def trace_rows(trace: Trace, episode: int = 0) -> list[list[Any]]:
    """One row per (tick, agent) of one episode, in :data:`TRACE_COLUMNS` order."""
    b = episode
    end = int(trace.end_tick[b])
    n = trace.ft.shape[2]
    step_deg = 360.0 / trace.n_headings
    rows: list[list[Any]] = []
    for t in range(end + 1):
        for i in range(n):
            rows.append([
                t, round(t * trace.dt_s, 10), i,
                *trace.ship[t, b].tolist(), *trace.honeypot[t, b].tolist(),
                *trace.ft[t, b, i].tolist(), int(trace.heading[t, b, i]) * step_deg,
                *trace.decoy[t, b, i].tolist(), *trace.attacker[t, b, i].tolist(),
                math.degrees(float(trace.gamma[t, b, i])),
                float(trace.miss[t, b, i]), float(trace.gate[t, b, i]),
                int(trace.in_fov[t, b, i]), int(trace.passed[t, b, i]),
                float(trace.reward[t, b, i]), float(trace.max_regret[t, b, i]),
                int(trace.fallback[t, b, i]),
            ])
    return rows
