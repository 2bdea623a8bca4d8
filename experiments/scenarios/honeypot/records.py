"""The honeypot's records: its trace read back into a :class:`~batch.Trace`, and the
in-process runner's trace written as rows of the same table."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from experiments.errors import TraceError
from experiments.scenarios.honeypot.batch import Trace, observe
from experiments.scenarios.honeypot.dynamics import WorldState
from experiments.scenarios.honeypot.learner_params import LearnerParams
from experiments.scenarios.honeypot.world import schema
from experiments.scenarios.honeypot.world_params import WorldParams
from world.recorder import trace_columns

TRACE_COLUMNS: tuple[str, ...] = (
    "tick", "time_s", "agent", "ship_x", "ship_y", "honeypot_x", "honeypot_y", "ft_x", "ft_y",
    "ft_heading_deg", "decoy_x", "decoy_y", "attacker_x", "attacker_y", "attacker_heading_deg",
    "miss_m", "gate_m", "in_fov", "passed", "reward", "max_avg_regret", "fallback",
)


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
                float(trace.reward[t, b, i]), float(trace.max_avg_regret[t, b, i]),
                int(trace.fallback[t, b, i]),
            ])
    return rows


def read_trace(
    path: Path, world: WorldParams, learner: LearnerParams, first_seed: int = 0
) -> tuple[Trace, list[int]]:
    """Read a world process's ``trace.csv`` back into a :class:`Trace`, one row per episode.

    Derived quantities are recomputed from the raw state with the same functions as the
    in-process runner. A partial last line, or a last tick missing some agents' rows (a run
    killed while writing), is dropped. Returns the trace and the episode numbers.
    """
    n = world.n_agents
    raw_columns = trace_columns(schema(world), n)
    index = {name: k for k, name in enumerate(raw_columns)}
    episodes: dict[int, dict[int, list[list[str]]]] = {}
    with path.open(encoding="utf-8", newline="") as fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        if header is None or tuple(header) != raw_columns:
            raise TraceError(f"{path} is not a trace of this honeypot world "
                             f"(header {header!r})")
        for row in reader:
            if len(row) != len(raw_columns):
                continue
            e, t = int(row[0]), int(row[1])
            episodes.setdefault(e, {}).setdefault(t, []).append(row)
    if not episodes:
        raise TraceError(f"{path} holds no complete tick")
    per_episode: list[dict[str, NDArray[np.generic]]] = []
    ends: list[int] = []
    for e in sorted(episodes):
        ticks = sorted(t for t, rows in episodes[e].items() if len(rows) == n)
        ticks = [t for k, t in enumerate(ticks) if t == k]  # contiguous from 0
        rows = [sorted(episodes[e][t], key=lambda r: int(r[index["agent"]])) for t in ticks]
        table = np.array(rows, dtype=object)  # (T+1, N, columns)

        def col(name: str, dtype: type = np.float64, table: Any = table) -> NDArray[Any]:
            raw = table[:, :, index[name]]
            if dtype is np.float64:
                return np.array([[float(x) if x != "" else np.nan for x in r] for r in raw])
            return np.array(raw.astype(np.int64), dtype=dtype)

        state = WorldState(
            tick=0,
            ship=np.stack([col("ship_x")[:, 0], col("ship_y")[:, 0]], axis=-1),
            honeypot=np.stack([col("honeypot_x")[:, 0], col("honeypot_y")[:, 0]], axis=-1),
            ft=np.stack([col("ft_x"), col("ft_y")], axis=-1),
            ft_heading=col("ft_heading", np.int64),
            attacker=np.stack([col("attacker_x"), col("attacker_y")], axis=-1),
            gamma=col("gamma"),
            los=col("los"),
        )
        arrays = observe(world, learner, state)  # the ticks act as the batch axis
        arrays["reward"] = col("reward")
        arrays["reward"][0] = np.nan
        arrays["max_avg_regret"] = col("max_avg_regret")
        arrays["max_avg_regret"][0] = np.nan
        arrays["fallback"] = np.nan_to_num(col("fallback")).astype(bool)
        per_episode.append(arrays)
        ends.append(len(ticks) - 1)
    t_max = max(ends)
    stacked: dict[str, NDArray[Any]] = {}
    for key in per_episode[0]:
        padded = []
        for arrays, end in zip(per_episode, ends, strict=True):
            a = arrays[key]
            pad = np.repeat(a[-1:], t_max - end, axis=0)
            padded.append(np.concatenate([a, pad]) if t_max > end else a)
        stacked[key] = np.stack(padded, axis=1)
    trace = Trace(
        dt_s=world.dt_s, n_headings=world.n_headings,
        seeds=first_seed + np.array(sorted(episodes), dtype=np.int64),
        end_tick=np.array(ends, dtype=np.int64),
        **stacked,
    )
    return trace, sorted(episodes)
