"""Regret matching: the update rules and the policy, as properties."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from agents import RegretMatcher, RegretMatcherPlus
from agents.regret import discounted_update, instant_regret, matching_weights, normalise, sample

finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)


@st.composite
def regrets_and_mask(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray]:
    k = draw(st.integers(1, 40))
    avg = draw(hnp.arrays(np.float64, k, elements=finite))
    mask = draw(hnp.arrays(np.bool_, k))
    mask[draw(st.integers(0, k - 1))] = True
    return avg, mask


@given(regrets_and_mask(), st.booleans())
def test_policy_is_a_distribution_on_the_mask(data: tuple[np.ndarray, np.ndarray],
                                              use_fallback: bool) -> None:
    avg, mask = data
    rm = RegretMatcher(n_actions=avg.size, seed=0)
    rm._average = avg  # a state reached by some history
    fallback = int(np.flatnonzero(mask)[0]) if use_fallback else None
    p = rm.policy(mask, fallback)
    assert np.all(p >= 0.0)
    assert p.sum() == pytest.approx(1.0)
    assert np.all(p[~mask] == 0.0)
    a = rm.act(mask, fallback)
    assert mask[a] and p[a] > 0.0


@given(regrets_and_mask())
def test_policy_is_proportional_to_positive_regret(data: tuple[np.ndarray, np.ndarray]) -> None:
    avg, mask = data
    w = matching_weights(avg, mask)
    if (w > 0).any():
        np.testing.assert_allclose(normalise(w) * w.sum(), w, rtol=1e-9, atol=1e-300)
        assert np.all(w[avg <= 0] == 0.0)


@given(hnp.arrays(np.float64, (5, 7), elements=st.floats(0.0, 10.0)),
       hnp.arrays(np.float64, 5, elements=st.floats(0.0, 0.999999)))
def test_sample_picks_positive_weight_and_is_shape_independent(
    w: np.ndarray, u: np.ndarray
) -> None:
    w[:, 3] += 1.0  # every row needs a positive weight
    batch = sample(w, u)
    rows = np.array([sample(w[i], u[i]) for i in range(5)])
    assert np.array_equal(batch, rows)
    assert np.all(w[np.arange(5), batch] > 0.0)


def test_sample_follows_the_distribution() -> None:
    w = np.array([1.0, 0.0, 3.0])
    u = np.random.default_rng(0).random(40_000)
    counts = np.bincount(sample(np.broadcast_to(w, (u.size, 3)), u), minlength=3)
    np.testing.assert_allclose(counts / u.size, [0.25, 0.0, 0.75], atol=0.01)


@settings(max_examples=50)
@given(hnp.arrays(np.float64, (30, 4), elements=st.floats(-100, 100)))
def test_one_over_t_is_the_running_mean(payoffs: np.ndarray) -> None:
    """Eq. (3): with ρ_t = 1/t the average regret is the mean of the instant regrets."""
    rm = RegretMatcher(n_actions=4, rho=None)
    played = np.arange(30) % 4
    for u, a in zip(payoffs, played, strict=True):
        rm.update(u, int(a))
    expected = (payoffs - payoffs[np.arange(30), played][:, None]).mean(axis=0)
    np.testing.assert_allclose(rm.average_regret, expected, atol=1e-9)


def test_constant_rho_is_exponential_forgetting() -> None:
    """Eq. (4) unrolled: R̄_t = Σ ρ(1−ρ)^{t−τ} R_τ from R̄_0 = 0."""
    rng = np.random.default_rng(3)
    rho = 0.3
    rs = rng.normal(size=(20, 3))
    avg = np.zeros(3)
    for r in rs:
        avg = discounted_update(avg, r, rho, None)
    weights = rho * (1 - rho) ** np.arange(19, -1, -1)
    np.testing.assert_allclose(avg, weights @ rs)


def test_discounted_update_leaves_masked_out_entries() -> None:
    avg = np.array([1.0, 2.0, 3.0])
    out = discounted_update(avg, np.zeros(3), 0.5, np.array([True, False, True]))
    np.testing.assert_array_equal(out, [0.5, 2.0, 1.5])
    np.testing.assert_array_equal(avg, [1.0, 2.0, 3.0])  # not mutated


def test_instant_regret_is_zero_for_the_played_action() -> None:
    u = np.array([[1.0, 5.0, -2.0], [0.0, 0.0, 1.0]])
    r = instant_regret(u, np.array([1, 2]))
    np.testing.assert_array_equal(r, [[-4.0, 0.0, -7.0], [-1.0, -1.0, 0.0]])


def test_regret_matching_plus_keeps_regrets_non_negative() -> None:
    rm = RegretMatcherPlus(n_actions=3, rho=None, seed=1)
    rng = np.random.default_rng(2)
    for _ in range(200):
        rm.update(rng.normal(size=3), rm.act())
        assert np.all(rm.average_regret >= 0.0)


def test_no_positive_regret_plays_uniform_or_fallback() -> None:
    rm = RegretMatcher(n_actions=4, seed=0)
    np.testing.assert_allclose(rm.policy(), [0.25] * 4)
    mask = np.array([True, False, True, False])
    np.testing.assert_allclose(rm.policy(mask), [0.5, 0.0, 0.5, 0.0])
    np.testing.assert_allclose(rm.policy(mask, fallback=2), [0.0, 0.0, 1.0, 0.0])
    with pytest.raises(ValueError, match="fallback"):
        rm.policy(mask, fallback=1)


def test_bad_arguments_are_refused() -> None:
    with pytest.raises(ValueError, match="rho"):
        RegretMatcher(3, rho=1.5)
    rm = RegretMatcher(3)
    with pytest.raises(ValueError, match="payoffs"):
        rm.update(np.zeros(4), 0)
    with pytest.raises(ValueError, match="played"):
        rm.update(np.zeros(3), 3)
    with pytest.raises(ValueError, match="mask"):
        rm.policy(np.zeros(3, dtype=bool))


def test_same_seed_same_actions() -> None:
    a = RegretMatcher(5, seed=7)
    b = RegretMatcher(5, seed=7)
    assert [a.act() for _ in range(50)] == [b.act() for _ in range(50)]


def _self_play(game: Any, make: Any, rounds: int) -> np.ndarray:
    """Every player of ``game`` learning against the others' plays for ``rounds`` rounds:
    the joint plays."""
    rngs = np.random.default_rng(0).spawn(game.n_players)
    players = [make(game, i, r) for i, r in enumerate(rngs)]
    plays = np.zeros((rounds, game.n_players), dtype=np.int64)
    for t in range(rounds):
        a = [p.act() for p in players]
        plays[t] = a
        for i, p in enumerate(players):
            others = [np.eye(game.n_actions[j])[a[j]] for j in range(game.n_players) if j != i]
            p.update(game.against(i, others), a[i])
    return plays


def test_conditional_regret_matching_reaches_a_correlated_equilibrium() -> None:
    """Shapley's game: unconditional regret matching reaches a coarse correlated
    equilibrium that is far from a correlated one; conditional regret matching (Hart &
    Mas-Colell 2000) comes much closer to a correlated equilibrium."""
    from agents.regret import ConditionalRegretMatcher
    from experiments.scenarios.matrix.games import BUILTIN, cce_gap, ce_gap, joint_distribution

    game = BUILTIN["shapley"]

    def conditional(g: Any, i: int, rng: np.random.Generator) -> ConditionalRegretMatcher:
        k = g.n_actions[i]
        return ConditionalRegretMatcher(k, 2.0 * float(np.abs(g.payoffs[i]).max()) * k, rng=rng)

    def unconditional(g: Any, i: int, rng: np.random.Generator) -> RegretMatcher:
        return RegretMatcher(g.n_actions[i], rng=rng)

    rm = joint_distribution(game, _self_play(game, unconditional, 20_000))
    crm = joint_distribution(game, _self_play(game, conditional, 20_000))
    assert cce_gap(game, rm) < 0.01 and ce_gap(game, rm) > 0.1  # a CCE, not a CE
    assert ce_gap(game, crm) < 0.08 and ce_gap(game, crm) < ce_gap(game, rm) / 2


def test_conditional_regret_matching_plays_a_distribution() -> None:
    from agents.regret import ConditionalRegretMatcher

    crm = ConditionalRegretMatcher(3, 6.0, rng=np.random.default_rng(1))
    assert np.allclose(crm.policy(), 1 / 3)  # before any round
    crm.update(np.array([0.0, 3.0, -1.0]), played=0)  # action 1 would have won by 3
    p = crm.policy()
    assert p.sum() == pytest.approx(1.0) and p[1] == pytest.approx(3.0 / 6.0) and p[2] == 0.0
    with pytest.raises(ValueError, match="regret matrix"):
        crm.restore(np.zeros(3), 1)
