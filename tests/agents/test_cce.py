"""Theorem 1 on fixed matrix games: under ρ_t = 1/t the empirical joint distribution of play
is an ε-CCE with ε ≤ 0.01 × payoff range after 20 000 steps (Hart & Mas-Colell 2000)."""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
import pytest

from agents import RegretMatcher, RegretMatcherPlus

STEPS = 20_000


def _rps() -> list[np.ndarray]:
    a = np.array([[0.0, -1.0, 1.0], [1.0, 0.0, -1.0], [-1.0, 1.0, 0.0]])
    return [a, -a.T]


def _shapley() -> list[np.ndarray]:
    a = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    b = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    return [a, b.T]


def _coordination() -> list[np.ndarray]:
    a = np.array([[2.0, 0.0], [0.0, 1.0]])
    return [a, a.copy()]


def _random3() -> list[np.ndarray]:
    """Three players with 3, 2 and 3 actions; payoffs[i][own, other1, other2]."""
    rng = np.random.default_rng(11)
    shape = (3, 2, 3)
    full = [rng.uniform(0.0, 1.0, size=shape) for _ in range(3)]
    # Re-index so that each player's own action is the first axis.
    return [full[0], np.moveaxis(full[1], 1, 0), np.moveaxis(full[2], 2, 0)]


GAMES = {"rock-paper-scissors": _rps, "shapley": _shapley, "coordination": _coordination,
         "random-3-player": _random3}


def _own_first(payoffs: list[np.ndarray], i: int, joint: tuple[int, ...]) -> np.ndarray:
    """Player i's payoff for every own action, the others' actions as in ``joint``."""
    index: tuple[Any, ...] = (slice(None), *(a for j, a in enumerate(joint) if j != i))
    result: np.ndarray = payoffs[i][index]
    return result


def cce_gap(payoffs: list[np.ndarray], z: dict[tuple[int, ...], float]) -> float:
    """``ε(z) = max_i max_θ Σ_a z(a)·[uᵢ(θ, a₋ᵢ) − uᵢ(a)]`` from the joint distribution."""
    gap = -np.inf
    for i in range(len(payoffs)):
        dev = np.zeros(payoffs[i].shape[0])
        for joint, prob in z.items():
            u = _own_first(payoffs, i, joint)
            dev += prob * (u - u[joint[i]])
        gap = max(gap, float(dev.max()))
    return gap


def play(payoffs: list[np.ndarray], cls: type[RegretMatcher], seed: int) -> dict[str, Any]:
    players = [cls(p.shape[0], rho=None, seed=seed + i) for i, p in enumerate(payoffs)]
    counts: dict[tuple[int, ...], int] = {}
    for _ in range(STEPS):
        joint = tuple(p.act() for p in players)
        counts[joint] = counts.get(joint, 0) + 1
        for i, p in enumerate(players):
            p.update(_own_first(payoffs, i, joint), joint[i])
    return {"z": {a: c / STEPS for a, c in counts.items()}, "players": players}


@pytest.mark.slow
@pytest.mark.parametrize("game", sorted(GAMES))
@pytest.mark.parametrize("cls", [RegretMatcher, RegretMatcherPlus])
def test_empirical_play_is_an_epsilon_cce(game: str, cls: type[RegretMatcher]) -> None:
    payoffs = GAMES[game]()
    result = play(payoffs, cls, seed=0)
    span = max(float(p.max()) for p in payoffs) - min(float(p.min()) for p in payoffs)
    eps = cce_gap(payoffs, result["z"])
    assert eps <= 0.01 * span, f"{game}: ε = {eps:.4g} > 0.01 × {span}"
    if cls is RegretMatcher:
        # The learners' own average regret is the same quantity, player by player.
        own = max(float(p.average_regret.max()) for p in result["players"])
        assert own == pytest.approx(eps, abs=1e-9)


def test_cce_gap_detects_a_non_equilibrium() -> None:
    """The gap is positive for a distribution that is not a CCE (the test can fail)."""
    payoffs = _coordination()
    # Miscoordinated (0, 1): player 2 gains 2 by switching to action 0.
    assert cce_gap(payoffs, {(0, 1): 1.0}) == pytest.approx(2.0)
    assert cce_gap(payoffs, {(1, 1): 1.0}) <= 0.0  # a pure Nash equilibrium
    z: dict[tuple[int, ...], float] = {a: 0.0 for a in itertools.product(range(2), range(2))}
    z[(0, 0)] = 1.0
    assert cce_gap(payoffs, z) <= 0.0
