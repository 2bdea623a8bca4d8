"""Repeated normal-form games as a scenario: regret matching across processes, and the
coarse-correlated-equilibrium gap of the play (Theorem 1)."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np

from experiments.scenarios import Scenario, Scene
from experiments.scenarios.matrix.agent import MatrixLearnerParams, MatrixPlayer
from experiments.scenarios.matrix.games import cce_gap, ce_gap, joint_distribution
from experiments.scenarios.matrix.world import MatrixParams, MatrixWorld

METRICS: tuple[str, ...] = ("cce_gap", "cce_gap_normalised", "ce_gap", "ce_gap_normalised",
                             "rounds", "mean_payoff")


def plays(trace: Path, n_players: int) -> dict[int, np.ndarray]:
    """Each episode's joint plays ``(rounds, N)``, as the world applied them."""
    rows: dict[int, dict[int, list[int]]] = {}
    with trace.open(encoding="utf-8", newline="") as fh:
        for row in csv.DictReader(fh):
            if row.get("play") in (None, "", "-1"):
                continue
            ticks = rows.setdefault(int(row["episode"]), {})
            ticks.setdefault(int(row["tick"]), [-1] * n_players)[int(row["agent"])] = int(
                row["play"])
    return {e: np.array([t[k] for k in sorted(t) if min(t[k]) >= 0], dtype=np.int64)
            for e, t in sorted(rows.items())}


def metrics(world: MatrixParams, learner: MatrixLearnerParams, trace: Path,
            first_seed: int) -> list[dict[str, Any]]:
    """Per episode: the CCE and CE gaps of the empirical joint distribution of play, each
    divided by the game's payoff range too, the rounds played and the mean payoff over
    players."""
    game = world.load()
    out = []
    for joint in plays(trace, game.n_players).values():
        z = joint_distribution(game, joint)
        gap, ce = cce_gap(game, z), ce_gap(game, z)
        scale = game.payoff_range or 1.0
        mean = float(np.mean([game.payoffs[(i, *joint.T)].mean() for i in
                              range(game.n_players)])) if len(joint) else 0.0
        out.append({"cce_gap": gap, "cce_gap_normalised": gap / scale, "ce_gap": ce,
                    "ce_gap_normalised": ce / scale, "rounds": len(joint),
                    "mean_payoff": mean})
    return out


def gaps(world: MatrixParams, rounds: list[dict[int, Any]]) -> dict[str, float]:
    """The CCE and CE gaps of the joint play so far, each divided by the payoff range."""
    game = world.load()
    joint = np.array([[r[i]["play"] for i in range(game.n_players)] for r in rounds],
                     dtype=np.int64)
    z = joint_distribution(game, joint)
    scale = game.payoff_range or 1.0
    return {"CCE gap": cce_gap(game, z) / scale, "CE gap": ce_gap(game, z) / scale}


def joint_status(world: MatrixParams, rounds: list[dict[int, Any]]) -> str:
    """The CCE and CE gaps of the joint play so far (for ``decoynet watch``)."""
    gap = gaps(world, rounds)
    return (f"{world.load().name}, {len(rounds)} rounds: CCE gap {gap['CCE gap']:.4f}, "
            f"CE gap {gap['CE gap']:.4f} (of the payoff range)")


def scene(world: MatrixParams, latest: dict[int, Any], rounds: list[dict[int, Any]]
          ) -> Scene:
    """The gaps of the play so far, for ``decoynet dashboard``."""
    return Scene(values=gaps(world, rounds) if rounds else {})


def notes(world: MatrixParams, learner: MatrixLearnerParams) -> list[str]:
    """What the gap is measured against."""
    game = world.load()
    return [f"{game.name}: {game.n_players} players, actions {game.n_actions}, payoff range "
            f"{game.payoff_range:g}; Theorem 1: under ρ = 1/t the gap falls like O(1/√T)"]


SCENARIO = Scenario(
    name="matrix",
    world_params=MatrixParams,
    learner_params=MatrixLearnerParams,
    world=MatrixWorld,
    agent=MatrixPlayer,
    metrics=metrics,
    metric_names=METRICS,
    notes=notes,
    joint_status=joint_status,
    scene=scene,
    episode_ticks=lambda world: world.rounds,
)
