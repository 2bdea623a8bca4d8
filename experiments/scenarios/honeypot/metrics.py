"""Table 1's metrics, computed from a trace, vectorised over episodes.

* time to reach the honeypot: the first time at which *all* FTs are inside the disc;
* worst-case miss distance: ``min_i dᵢ`` at that time; for an episode that never reaches
  it, at the episode's end, where each ``dᵢ`` is read on the last tick before attacker i
  passed its FT (once past, pure PN's line-of-sight rate diverges and the attacker's
  heading spins, so its predicted miss no longer means anything);
* maximum separation: ``max`` over time and FT pairs of ``r_jk``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from experiments.scenarios.honeypot.batch import Trace
from experiments.scenarios.honeypot.world_params import WorldParams

F64 = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class EpisodeMetrics:
    """Metrics of one episode (the ``--json`` record of a run)."""

    reached: bool
    time_to_honeypot_s: float | None
    worst_case_miss_m: float
    max_separation_m: float
    closest_approach_m: float
    end_time_s: float

    def as_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return asdict(self)


def separation(ft: F64) -> F64:
    """Largest FT pair distance ``max_{j,k} r_jk`` per leading index of ``(..., N, 2)``."""
    d = ft[..., :, None, :] - ft[..., None, :, :]
    result: F64 = np.hypot(d[..., 0], d[..., 1]).max(axis=(-2, -1))
    return result


def episode_metrics(world: WorldParams, trace: Trace) -> list[EpisodeMetrics]:
    """Table 1's metrics of every episode of ``trace``."""
    ticks = np.arange(trace.ticks + 1)
    live = ticks[:, None] <= trace.end_tick[None, :]  # (T+1, B)
    hp = trace.ft - trace.honeypot[:, :, None, :]
    inside = (np.hypot(hp[..., 0], hp[..., 1]) <= 0.5 * world.honeypot_diameter_m).all(axis=-1)
    inside &= live
    reached: NDArray[np.bool_] = np.any(inside, axis=0)
    first = np.where(reached, np.argmax(inside, axis=0), trace.end_tick)
    b = np.arange(trace.seeds.size)
    passed = trace.passed & live[..., None]
    pass_tick = np.where(passed.any(axis=0), np.argmax(passed, axis=0), trace.end_tick[:, None])
    final_tick = np.maximum(pass_tick - 1, 0)  # (B, N)
    final_miss = np.take_along_axis(trace.miss, final_tick[None], axis=0)[0]
    worst = np.where(reached, trace.miss[first, b].min(axis=-1), final_miss.min(axis=-1))
    sep = np.where(live, separation(trace.ft), 0.0).max(axis=0)
    rng = trace.attacker - trace.ship[:, :, None, :]
    closest = np.where(live, np.hypot(rng[..., 0], rng[..., 1]).min(axis=-1), np.inf).min(axis=0)
    return [
        EpisodeMetrics(
            reached=bool(reached[i]),
            time_to_honeypot_s=float(first[i] * trace.dt_s) if reached[i] else None,
            worst_case_miss_m=float(worst[i]),
            max_separation_m=float(sep[i]),
            closest_approach_m=float(closest[i]),
            end_time_s=float(trace.end_tick[i] * trace.dt_s),
        )
        for i in range(trace.seeds.size)
    ]


def _mean_std(values: list[float]) -> dict[str, float | None]:
    if not values:
        return {"mean": None, "std": None}
    arr = np.asarray(values)
    std = float(arr.std(ddof=1)) if arr.size > 1 else 0.0
    return {"mean": float(arr.mean()), "std": std}


def summarise(episodes: list[EpisodeMetrics]) -> dict[str, Any]:
    """Mean ± sample std over episodes, as in Table 1 (time: over those that reached)."""
    times = [e.time_to_honeypot_s for e in episodes if e.time_to_honeypot_s is not None]
    return {
        "reached_fraction": sum(e.reached for e in episodes) / max(len(episodes), 1),
        "time_to_honeypot_s": _mean_std(times),
        "worst_case_miss_m": _mean_std([e.worst_case_miss_m for e in episodes]),
        "max_separation_m": _mean_std([e.max_separation_m for e in episodes]),
        "closest_approach_m": _mean_std([e.closest_approach_m for e in episodes]),
    }


def relative_error(ours: float | None, paper: float | None) -> float | None:
    """``ours / paper − 1``, or None when either is missing."""
    if ours is None or paper is None or paper == 0 or math.isnan(ours):
        return None
    return ours / paper - 1.0
