"""The decoy learner: counterfactuals, feasibility, and per-agent equals batched."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from experiments.scenarios.honeypot import dynamics as dyn
from experiments.scenarios.honeypot import learner_kernels as learning
from experiments.scenarios.honeypot.learner_params import LearnerParams
from experiments.scenarios.honeypot.world_kernels import advance
from experiments.scenarios.honeypot.world_params import WorldParams
from tests.experiments.scenarios.honeypot import reference

WORLD = WorldParams()


def _advanced_state(ticks: int = 120, batch: int = 3) -> dyn.WorldState:
    rng = np.random.default_rng(5)
    s = dyn.initial(WORLD, batch=batch)
    h = s.ft_heading
    for _ in range(ticks):
        h = np.remainder(h + rng.integers(-2, 3, size=h.shape), 36)
        s = advance(WORLD, s, h)
    return s


@pytest.mark.parametrize("reward", ["cooperative", "non_cooperative"])
def test_counterfactual_of_played_heading_is_the_received_reward(reward: str) -> None:
    learner = LearnerParams.model_validate({"reward": reward})
    s = _advanced_state()
    agents = np.arange(4)
    mem = learning.start(learner, WORLD, s, agents)
    played = learning.choose(mem, np.full((3, 4), 0.5))
    s1 = advance(WORLD, s, played)
    # The reward of eq. (2) evaluated directly on the state the joint action produced.
    d = dyn.miss(WORLD, learner.miss_model, s1)
    if reward == "cooperative":
        pairs = s1.ft[:, :, None] - s1.ft[:, None]
        sep = np.hypot(pairs[..., 0], pairs[..., 1]).max(axis=(1, 2))
        hp = s1.ft - s1.honeypot[:, None]
        direct = (d.min(axis=1)[:, None] - 20 * sep[:, None]
                  - 20 * np.hypot(hp[..., 0], hp[..., 1]))
    else:
        direct = d
    got = learning.realised_rewards(learner, WORLD, s, s1)
    assert got.shape == (3, 4)
    np.testing.assert_allclose(got, direct, rtol=1e-12)


def test_one_agent_alone_computes_bit_identical_payoffs() -> None:
    """A decoy process learns for itself only: its numbers equal the batched runner's."""
    learner = LearnerParams()
    s = _advanced_state(batch=1)
    all_agents = np.arange(4)
    mem = learning.start(learner, WORLD, s, all_agents)
    played = learning.choose(mem, np.array([[0.1, 0.4, 0.6, 0.9]]))
    s1 = advance(WORLD, s, played)
    batched, info = learning.learn(learner, WORLD, mem, played, s1)
    for i in range(4):
        own = learning.start(learner, WORLD, s, np.array([i]))
        assert np.array_equal(own.weights[0, 0], mem.weights[0, i])
        alone, info_i = learning.learn(learner, WORLD, own, played[:, [i]], s1)
        assert np.array_equal(alone.regret[0, 0], batched.regret[0, i])
        assert np.array_equal(alone.weights[0, 0], batched.weights[0, i])
        assert np.array_equal(info_i.reward[0, 0], info.reward[0, i])


def test_others_max_separation_matches_brute_force() -> None:
    rng = np.random.default_rng(0)
    ft = rng.normal(size=(6, 7, 2)) * 100
    agents = np.arange(7)
    got = reference._others_max_separation(ft, agents)
    for b, i in itertools.product(range(6), range(7)):
        rest = [k for k in range(7) if k != i]
        brute = max(np.hypot(*(ft[b, j] - ft[b, k])) for j, k in itertools.combinations(rest, 2))
        assert got[b, i] == brute


def test_turn_window_has_nineteen_headings() -> None:
    m = reference.turn_mask(WORLD, np.array([9, 0, 35]))
    assert m.sum(axis=-1).tolist() == [19, 19, 19]
    assert m[0, 0] and m[0, 18] and not m[0, 19] and not m[0, 35]


def test_feasible_set_respects_the_range_gate_in_the_fov() -> None:
    s = _advanced_state(ticks=150)
    agents = np.arange(4)
    memory = learning.start(LearnerParams(), WORLD, s, agents)
    gate, aset = memory.gate, memory.action_set
    turn = reference.turn_mask(WORLD, s.ft_heading)
    fov = dyn.ship_in_fov(WORLD, s)
    assert fov.any()
    assert np.all(aset <= turn)
    assert np.all(np.any(aset, axis=-1))
    some_ok = np.any(turn & (np.abs(gate) <= WORLD.gate_m), axis=-1)
    inside = fov[..., None] & some_ok[..., None] & aset
    assert np.all(np.abs(gate)[inside] <= WORLD.gate_m)


def test_regret_domain_action_set_forgets_headings_that_leave() -> None:
    learner = LearnerParams()
    s = _advanced_state(batch=1)
    mem = learning.start(learner, WORLD, s, np.arange(4))
    for _ in range(20):
        played = learning.choose(mem, np.full((1, 4), 0.3))
        s = advance(WORLD, s, played)
        mem, _ = learning.learn(learner, WORLD, mem, played, s)
        assert np.all(mem.regret[~mem.action_set] == 0.0)
        assert np.all(mem.count[~mem.action_set] == 0.0)
        assert np.all(mem.weights[~mem.action_set] == 0.0)


def test_learner_params_validate() -> None:
    with pytest.raises(ValueError, match="rho"):
        LearnerParams(rho=0.0)
    with pytest.raises(ValueError, match="reward"):
        LearnerParams.model_validate({"reward": "selfish"})


def test_adaptive_rho_follows_drift_and_averages_noise() -> None:
    """The tracking signal: regrets that drift one way forget fast (ρ near 1); regrets that
    only scatter average long (ρ small: φ/(2 − φ) for a sign that alternates)."""
    from dataclasses import replace as with_

    learner = LearnerParams(rho_adaptive=True, rho_smoothing=0.2)
    domain = np.ones((1, 1, 4), dtype=bool)
    zeros = np.zeros((1, 1, 4))

    def run(instants: list[np.ndarray]) -> float:
        start = dyn.initial(WorldParams(), batch=1)
        memory = with_(reference.start(learner, WorldParams(), start, np.array([0])),
                       regret=zeros, track=zeros, spread=zeros)
        rho: np.ndarray = np.zeros(1)
        for t, r in enumerate(instants, start=1):
            rho, track, spread = reference._adaptive_rho(learner, memory, r, domain, 1.0 / t)
            memory = with_(memory, regret=memory.regret + rho * (r - memory.regret),
                           track=track, spread=spread)
        return float(rho.max())

    drift = [np.full((1, 1, 4), 5.0 * t) for t in range(60)]
    noise = [np.full((1, 1, 4), (-1.0) ** t) for t in range(60)]
    assert run(drift) > 0.5
    assert run(noise) == pytest.approx(0.2 / (2 - 0.2), abs=0.01)


def test_adaptive_rho_refuses_a_fixed_rho_too() -> None:
    with pytest.raises(ValueError, match="leave rho unset"):
        LearnerParams(rho_adaptive=True, rho=0.95)
