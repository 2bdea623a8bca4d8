"""The Honeypot Ambush of the paper, as decoynet's first scenario plug-in."""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any

import numpy as np

from comms.payload import Payload
from experiments.scenarios import Scenario, Scene
from experiments.scenarios.honeypot.agent import HoneypotDecoy
from experiments.scenarios.honeypot.batch import run_inprocess
from experiments.scenarios.honeypot.geometry import line_miss, unit
from experiments.scenarios.honeypot.learner_params import LearnerParams
from experiments.scenarios.honeypot.metrics import episode_metrics
from experiments.scenarios.honeypot.records import read_trace
from experiments.scenarios.honeypot.schemes import PAPER_TABLE1, SCHEMES
from experiments.scenarios.honeypot.world import HoneypotWorld
from experiments.scenarios.honeypot.world_params import WorldParams

#: The per-episode metrics that sweeps tabulate (Table 1's, and the closest approach).
METRICS: tuple[str, ...] = ("reached", "time_to_honeypot_s", "worst_case_miss_m",
                            "max_separation_m", "closest_approach_m")


def metrics(world: WorldParams, learner: LearnerParams, trace: Path,
            first_seed: int) -> list[dict[str, Any]]:
    """Table 1's metrics of every episode of a recorded run."""
    read, _ = read_trace(trace, world, learner, first_seed)
    return [e.as_dict() for e in episode_metrics(world, read)]


def batch(world: WorldParams, learner: LearnerParams, seeds: list[int]
          ) -> list[dict[str, Any]]:
    """Table 1's metrics of an episode per seed, all in one vectorised batch."""
    return [e.as_dict() for e in episode_metrics(world, run_inprocess(world, learner, seeds))]


#: How a sweep's plots title the metrics.
TITLES = {"reached": "success rate", "time_to_honeypot_s": "time to honeypot (s)",
          "worst_case_miss_m": "worst-case miss (m)", "max_separation_m": "max separation (m)"}


def paper_notes(world: WorldParams, learner: LearnerParams) -> list[str]:
    """The paper's Table 1 row for this scheme, when the run is the paper's setting."""
    if world.scenario != "behind" or world.n_agents != 4:
        return []
    name = ("non_cooperative" if learner.reward == "non_cooperative" else
            "rm_rho_1_over_t" if learner.rho is None else
            "rm_rho_0.95" if learner.rho == 0.95 else None)
    if name is None:
        return []
    p = PAPER_TABLE1[name]
    t = "not reached" if p["time_mean"] is None else f"{p['time_mean']} ± {p['time_std']} s"
    return [f"paper, {name}: time {t}, worst miss {p['miss_mean']} ± {p['miss_std']} m, "
            f"max separation {p['sep_mean']} ± {p['sep_std']} m"]


def _misses(obs: list[Payload]) -> list[float]:
    """Each attacker's predicted miss distance, from what its decoy senses."""
    return [float(line_miss(o["ship"], o["attacker"], unit(np.array(o["gamma"])))) for o in obs]


def status(latest: dict[int, Payload]) -> str:
    """Miss distance per decoy, FT separation and distance to the honeypot, from what each
    decoy senses."""
    obs = [latest[i] for i in sorted(latest)]
    miss = _misses(obs)
    sep = max((math.dist(a["ft"], b["ft"]) for a, b in itertools.combinations(obs, 2)),
              default=0.0)
    hp = [math.dist(o["ft"], o["honeypot"]) for o in obs]
    return ("miss " + " ".join(f"{d:7.1f}" for d in miss) + f" m | separation {sep:6.1f} m"
            " | honeypot " + " ".join(f"{d:6.1f}" for d in hp) + " m")


def scene(world: WorldParams, latest: dict[int, Payload], rounds: list[dict[int, Payload]]
          ) -> Scene:
    """The plan view of the engagement as the decoys sense it (Fig. 3 live): the HVA, the
    honeypot, each decoy's false target and its attacker, with the FTs' and attackers'
    trails; and the worst miss distance."""
    obs = [latest[i] for i in sorted(latest)]
    if not obs:
        return Scene()

    def xy(v: Any) -> tuple[float, float]:
        return float(v[0]), float(v[1])

    return Scene(points={"HVA": [xy(obs[0]["ship"])], "honeypot": [xy(obs[0]["honeypot"])],
                         "false targets": [xy(o["ft"]) for o in obs],
                         "attackers": [xy(o["attacker"]) for o in obs]},
                 trails=("false targets", "attackers"),
                 values={"worst miss (m)": min(_misses(obs))})


SCENARIO = Scenario(
    name="honeypot",
    world_params=WorldParams,
    learner_params=LearnerParams,
    world=HoneypotWorld,
    agent=HoneypotDecoy,
    metrics=metrics,
    metric_names=METRICS,
    notes=paper_notes,
    status=status,
    episode_ticks=lambda world: world.max_ticks + 1,  # cut at tick max_ticks
    schemes=SCHEMES,
    metric_titles=TITLES,
    batch=batch,
    position="position",
    scene=scene,
)
