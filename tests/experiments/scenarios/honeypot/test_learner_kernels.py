"""The compiled learner equals the NumPy reference, one step at a time from the same
memory and state, under every switch; decoys learning together equal each alone."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from agents.seeding import agent_draws, run_seeds
from experiments.scenarios.honeypot import dynamics as dyn
from experiments.scenarios.honeypot import learner_kernels as compiled
from experiments.scenarios.honeypot.decoy import DecoyMemory
from experiments.scenarios.honeypot.learner_params import LearnerParams
from experiments.scenarios.honeypot.world_kernels import advance
from experiments.scenarios.honeypot.world_params import WorldParams
from tests.experiments.scenarios.honeypot import reference
from tests.experiments.scenarios.honeypot.reference import assert_close

MEMORY = ("regret", "count", "action_set", "weights", "gate", "track", "spread")
LOOK = ("ft", "attacker", "gamma", "los")
REPORT = ("reward", "max_avg_regret", "fallback")


def _identical(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal in shape, type and every bit (the sign of a zero included)."""
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


def _assert_same(where: object, a: DecoyMemory, b: DecoyMemory) -> None:
    assert a.t == b.t
    for name in MEMORY:
        assert_close(getattr(a, name), getattr(b, name), (where, name))
    for name in LOOK:
        assert_close(getattr(a.lookahead, name), getattr(b.lookahead, name), (where, name))


def _draws(world: WorldParams, seeds: list[int]) -> list[list[Any]]:
    n, k = world.n_agents, world.n_headings
    return [[agent_draws(s, k, world.max_ticks) for s in run_seeds(seed, n).agents]
            for seed in seeds]


def _episode(world: WorldParams, learner: LearnerParams, seeds: list[int],
             groups: list[tuple[int, ...]]) -> int:
    """Play a batch of episodes (one per seed) with the compiled learner, each group of
    decoys in one call; at every tick the reference learner takes the same memory, choice
    and state, and must reach the same memory and report."""
    draws = _draws(world, seeds)
    state = dyn.initial(world, batch=len(seeds))
    memories: dict[tuple[int, ...], DecoyMemory] = {}
    for g in groups:
        noise = np.array([[d[i].initial_noise for i in g] for d in draws])
        memories[g] = compiled.start(learner, world, state, np.array(g), noise)
        _assert_same(0, reference.start(learner, world, state, np.array(g), noise),
                     memories[g])
    for tick in range(world.max_ticks):
        headings = np.zeros((len(seeds), world.n_agents), dtype=np.int64)
        for g, memory in memories.items():
            u = np.array([[d[i].uniforms[tick] for i in g] for d in draws])
            chosen = compiled.choose(memory, u)
            assert _identical(chosen, reference.choose(memory, u)), tick
            headings[:, list(g)] = chosen
        state = advance(world, state, headings)
        for g, memory in memories.items():
            ref, ref_report = reference.learn(learner, world, memory, headings[:, list(g)],
                                              state)
            memories[g], report = compiled.learn(learner, world, memory,
                                                 headings[:, list(g)], state)
            _assert_same(tick, ref, memories[g])
            for name in REPORT:
                assert_close(getattr(ref_report, name), getattr(report, name), (tick, name))
        if dyn.attackers_passed(world, state).all():
            break
    return tick


def _episode_each(world: WorldParams, learner: LearnerParams, seeds: list[int]) -> None:
    """A batch of episodes with one decoy per call; beside it every decoy of every episode
    as its own memory of one episode, all learning in one call of
    :func:`compiled.learn_each` (the decoys of a process, each on the state it knows):
    the same numbers, bit for bit."""
    draws = _draws(world, seeds)
    state = dyn.initial(world, batch=len(seeds))
    ref = [compiled.start(learner, world, state, np.array([i]),
                          np.array([[d[i].initial_noise] for d in draws]))
           for i in range(world.n_agents)]
    one = dyn.initial(world, batch=1)
    mine = {(b, i): compiled.start(learner, world, one, np.array([i]),
                                   np.array([[draws[b][i].initial_noise]]))
            for b in range(len(seeds)) for i in range(world.n_agents)}
    for tick in range(world.max_ticks):
        headings = np.concatenate(
            [compiled.choose(ref[i], np.array([[d[i].uniforms[tick]] for d in draws]))
             for i in range(world.n_agents)], axis=1)
        state = advance(world, state, headings)
        ref = [compiled.learn(learner, world, ref[i], headings[:, [i]], state)[0]
               for i in range(world.n_agents)]
        keys = list(mine)
        rows = [b for b, _ in keys]  # memory j learns on episode j of this batch
        learned = compiled.learn_each(learner, world, [mine[key] for key in keys],
                                      np.array([headings[b, i] for b, i in keys]),
                                      state.rows(rows))
        for (b, i), (memory, _) in zip(keys, learned, strict=True):
            for name in MEMORY:
                assert _identical(getattr(ref[i], name)[b:b + 1], getattr(memory, name)), (
                    tick, b, i, name)
            mine[b, i] = memory
        if dyn.attackers_passed(world, state).all():
            break


SWITCHES: list[tuple[dict[str, Any], dict[str, Any]]] = [
    ({}, {}), ({"scenario": "front"}, {}), ({"scenario": "curved"}, {}),
    ({}, {"rho": 0.95}), ({}, {"reward": "non_cooperative"}),
    ({}, {"reward": "non_cooperative", "noncoop_miss": "velocity_line"}),
    ({}, {"variant": "rm_plus"}), ({}, {"rho_adaptive": True}), ({}, {"rho_clock": "global"}),
    ({}, {"decay": "others"}), ({}, {"positive_test": "instant"}), ({}, {"regret_domain": "all"}),
    ({}, {"initial_policy": "dirichlet"}), ({}, {"miss": "los_line"}),
    ({}, {"miss": "closest_approach"}), ({"gate_sides": "one_sided"}, {}),
    ({"fov_boresight": "line_of_sight"}, {}), ({"n_agents": 1}, {}), ({"n_agents": 6}, {}),
    ({"n_agents": 40, "max_time_s": 8.0}, {}),  # more FTs than the kernels pair all of
    ({"turn_limits_deg": (10.0, 20.0, 30.0, 40.0), "speed_factors": (1.0, 0.9, 1.1, 1.0)},
     {}),
    ({"n_headings": 300, "max_time_s": 20.0}, {"rho_adaptive": True}),
]


@pytest.mark.parametrize(("world_fields", "learner_fields"), SWITCHES)
def test_compiled_learner_equals_the_reference(world_fields: dict[str, Any],
                                                   learner_fields: dict[str, Any]) -> None:
    world = WorldParams.model_validate(world_fields)
    learner = LearnerParams.model_validate(learner_fields)
    n = world.n_agents
    # One decoy of one episode per call (a decoy process), then the whole team of a batch
    # of episodes in one call (decoys hosted together; the in-process runner).
    ticks = _episode(world, learner, [3], [(i,) for i in range(n)])
    assert ticks > 100 or world.max_ticks < 300
    _episode(world, learner, [4, 5, 6], [tuple(range(n))])
    _episode_each(world, learner, [7, 8])


def test_every_path_runs_on_the_kernels_warm_up_loaded() -> None:
    """Strided states (noisy sensing's views), read-only checkpoints, strided uniforms and
    decoys learning together call the kernels with the types the warm-up compiled: nothing
    compiles in the middle of a run."""
    from experiments.scenarios.honeypot.batch import run_inprocess

    world, learner = WorldParams(), LearnerParams()
    compiled.warm_up(learner, world)
    kernels: list[Any] = [compiled._learn_ahead, compiled._ahead, compiled._fov_terms,
                          compiled._policy, compiled._sample]
    before = [len(k.signatures) for k in kernels]
    noisy = WorldParams(sensing_sigma_m=5.0, sensing_sigma_deg=0.1, max_time_s=3.0)
    run_inprocess(noisy, learner, [1, 2])
    state = dyn.initial(world, batch=1)
    memory = compiled.start(learner, world, state, np.array([2]))
    regret, count = memory.regret.copy(), memory.count.copy()
    regret.setflags(write=False)
    count.setflags(write=False)
    resumed = compiled.resume(learner, world, state, np.array([2]), regret, count, 5)
    uniforms = np.random.default_rng(0).random((1, 4, 3))
    played = compiled.choose(resumed, uniforms[:, 2:3, 1])
    step = advance(world, state, np.zeros((1, 4), dtype=np.int64))
    compiled.learn_each(learner, world, [resumed, memory], np.concatenate([played[0]] * 2),
                        step.rows([0, 0]))
    assert [len(k.signatures) for k in kernels] == before


def _widest_by_every_pair(ft: np.ndarray, without: int) -> float:
    """The widest separation of two FTs but ``without``'s, pair by pair (eq. (2)'s)."""
    best = 0.0
    for j in range(ft.shape[0]):
        for q in range(ft.shape[0]):
            if without not in (j, q):
                best = max(best, float(np.hypot(*(ft[j] - ft[q]))))
    return best


def _team(shape: str, many: int, rng: np.random.Generator) -> np.ndarray:
    """FT positions ``(n, 2)`` of a team of ``shape`` (``many`` FTs but for ``pair`` and
    ``one``)."""
    n = {"pair": 2, "one": 1}.get(shape, many)
    if shape == "cluster":
        return rng.normal(0.0, 300.0, (n, 2)) + 2000.0
    if shape == "crowd":  # most FTs where none was heard of, a few spread
        ft = np.zeros((n, 2))
        ft[::9] = rng.normal(0.0, 2.0, (len(ft[::9]), 2))
        return ft
    if shape == "ring":  # every FT on the rim: none can be left out
        angle = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
        rim: np.ndarray = 1000.0 * np.stack([np.cos(angle), np.sin(angle)], axis=1)
        return rim
    if shape == "line":
        return np.stack([np.linspace(-5.0, 5.0, n), np.zeros(n)], axis=1)
    return np.full((n, 2), 3.5)


@pytest.mark.parametrize("shape", ["cluster", "crowd", "ring", "line", "same", "pair", "one"])
def test_the_widest_separation_is_that_of_every_pair(shape: str) -> None:
    ft = _team(shape, 60, np.random.default_rng(7))
    n = len(ft)
    batch = ft[None]
    for without in (-1, 0, n // 2, n - 1):
        best, one, other = compiled._widest(batch, 0, n, without)
        assert best == _widest_by_every_pair(ft, without), (shape, without)
        if best > 0.0:
            assert without not in (one, other)
            assert best == float(np.hypot(*(ft[one] - ft[other])))


@pytest.mark.parametrize("shape", ["cluster", "ring", "line", "same", "pair", "one"])
def test_the_farthest_candidates_hold_the_farthest_ft_of_every_heading(shape: str) -> None:
    """Eq. (2)'s separation of each look-ahead position from the others' FTs, taken over
    the candidates alone, is the max over every other FT, bit for bit."""
    rng = np.random.default_rng(11)
    ft = _team(shape, 80, rng)
    n = len(ft)
    k = 36
    for i in {0, n // 2, n - 1}:
        heading = np.linspace(0.0, 2 * np.pi, k, endpoint=False)
        step = rng.uniform(0.0, 50.0)
        lft = (ft[i] + step * np.stack([np.cos(heading), np.sin(heading)], axis=1))[None]
        out = np.empty(n, dtype=np.int64)
        count = compiled._farthest_candidates(ft[None], 0, n, i, lft, 0, out, np.empty(n))
        kept = out[:count]
        assert i not in kept and len(set(kept.tolist())) == count
        for q in lft[0]:
            every = max([float(((q - ft[j]) ** 2).sum()) for j in range(n) if j != i],
                        default=0.0)
            some = max([float(((q - ft[j]) ** 2).sum()) for j in kept], default=0.0)
            assert some == every, (shape, i)
        if shape == "cluster":
            assert count < n // 4  # a team's rim opposite, not the team
