"""The in-process runner: many seeds of one scheme stepped together, no network.

It runs the very code a world process and a decoy process run (:mod:`world_kernels` and
:mod:`learner_kernels`), batched over seeds and agents, so that a distributed run can be
checked against it exactly.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from agents.seeding import agent_draws, run_seeds
from experiments.scenarios.honeypot import decoy, sensing
from experiments.scenarios.honeypot import dynamics as dyn
from experiments.scenarios.honeypot.learner_params import LearnerParams
from experiments.scenarios.honeypot.world_params import WorldParams

F64 = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class Trace:
    """Per-tick record of ``B`` episodes, ticks ``0 … T`` (rewards for ticks ``1 … T``).

    Attributes:
        dt_s: the time step.
        n_headings: size of the heading table.
        seeds: the seed of each episode ``(B,)``.
        end_tick: the tick at which each episode ended ``(B,)``.
        ship, honeypot: ``(T+1, B, 2)``.
        ft, attacker, decoy: ``(T+1, B, N, 2)``.
        gamma: attacker headings ``(T+1, B, N)``.
        heading: FT heading indices ``(T+1, B, N)``.
        miss: miss distance under the learner's miss model ``(T+1, B, N)``.
        gate: range-gate offsets ``D`` ``(T+1, B, N)``.
        in_fov: HVA inside each attacker's FOV ``(T+1, B, N)``.
        passed: attacker past its closest approach to its FT ``(T+1, B, N)``.
        reward: reward received ``Uᵢ(a)`` at each tick ``(T+1, B, N)`` (NaN at tick 0).
        max_avg_regret: largest average regret over the action set ``(T+1, B, N)``.
        fallback: policy is the argmin-|D| fallback ``(T+1, B, N)``.
    """

    dt_s: float
    n_headings: int
    seeds: NDArray[np.int64]
    end_tick: NDArray[np.int64]
    ship: F64
    honeypot: F64
    ft: F64
    attacker: F64
    decoy: F64
    gamma: F64
    heading: NDArray[np.int64]
    miss: F64
    gate: F64
    in_fov: NDArray[np.bool_]
    passed: NDArray[np.bool_]
    reward: F64
    max_avg_regret: F64
    fallback: NDArray[np.bool_]

    @property
    def ticks(self) -> int:
        """Number of ticks ``T`` recorded after the initial state."""
        return int(self.ft.shape[0]) - 1

    @property
    def time_s(self) -> F64:
        """Time of each recorded tick ``(T+1,)``."""
        return np.arange(self.ticks + 1, dtype=np.float64) * self.dt_s


class _Recorder:
    """Collects per-tick arrays; stacked once at the end."""

    def __init__(self) -> None:
        self.rows: dict[str, list[NDArray[np.generic]]] = {}

    def add(self, **arrays: NDArray[np.generic]) -> None:
        for key, value in arrays.items():
            self.rows.setdefault(key, []).append(np.array(value, copy=True))

    def stacked(self) -> dict[str, NDArray[np.generic]]:
        return {key: np.stack(values) for key, values in self.rows.items()}


def observe(
    world: WorldParams, learner: LearnerParams, state: dyn.WorldState
) -> dict[str, NDArray[np.generic]]:
    """The recorded quantities of a state (any batch axis: seeds, or ticks of a trace)."""
    return {
        "ship": state.ship,
        "honeypot": state.honeypot,
        "ft": state.ft,
        "attacker": state.attacker,
        "decoy": dyn.decoy_positions(world, state),
        "gamma": state.gamma,
        "heading": state.ft_heading,
        "miss": dyn.miss(world, learner.miss_model, state),
        "gate": dyn.gate(state),
        "in_fov": dyn.ship_in_fov(world, state),
        "passed": dyn.attackers_passed(world, state),
    }


class _Team:
    """The decoys' learners over a batch of episodes: the whole team in one call when every
    decoy knows the same state, one call per decoy when each senses its own (noisy sensing,
    :mod:`sensing`, whose ``(B, T + 1, N, 6)`` draws are ``noise``)."""

    def __init__(self, learner: LearnerParams, world: WorldParams, state: dyn.WorldState,
                 initial_noise: F64, noise: F64 | None) -> None:
        from experiments.scenarios.honeypot import (
            learner_kernels as compiled,  # numba: loaded by the processes that learn only
        )

        self.learner, self.world, self.noise = learner, world, noise
        n = world.n_agents
        self.groups = ([np.arange(n, dtype=np.int64)] if noise is None
                       else [np.array([i], dtype=np.int64) for i in range(n)])
        self.memories = [compiled.start(learner, world, view, g, initial_noise[:, g])
                         for view, g in zip(self._views(state), self.groups, strict=True)]

    def _views(self, state: dyn.WorldState) -> list[dyn.WorldState]:
        """The state as each group knows it."""
        if self.noise is None:
            return [state]
        return sensing.views(state, self.noise[:, state.tick])

    def choose(self, uniforms: F64) -> NDArray[np.int64]:
        """Every decoy's heading ``(B, N)`` from this tick's uniforms ``(B, N)``."""
        from experiments.scenarios.honeypot import learner_kernels as compiled

        return np.concatenate([compiled.choose(m, uniforms[:, g])
                               for m, g in zip(self.memories, self.groups, strict=True)], axis=1)

    def learn(self, headings: NDArray[np.int64], state: dyn.WorldState) -> decoy.StepReport:
        """Algorithm 1 steps 4–7 for every decoy, after the world stepped to ``state``."""
        from experiments.scenarios.honeypot import learner_kernels as compiled

        reports = []
        for k, (view, g) in enumerate(zip(self._views(state), self.groups, strict=True)):
            self.memories[k], report = compiled.learn(self.learner, self.world, self.memories[k],
                                                      headings[:, g], view)
            reports.append(report)
        if len(reports) == 1:
            return reports[0]
        return decoy.StepReport(*(np.concatenate([getattr(r, f) for r in reports], axis=1)
                                  for f in ("reward", "max_avg_regret", "fallback")))


def run_inprocess(world: WorldParams, learner: LearnerParams, seeds: Sequence[int]) -> Trace:
    """Run one episode per seed, all seeds stepped together, and return the trace.

    Episode ``b`` uses the randomness of ``run_seeds(seeds[b], N)``: agent i's Dirichlet
    noise and its per-tick uniforms, exactly as a decoy process draws them, and the world's
    sensing noise, as the world process draws it.
    """
    n, k, t_max = world.n_agents, world.n_headings, world.max_ticks
    seeds_arr = np.asarray(seeds, dtype=np.int64)
    spawned = [run_seeds(int(s), n) for s in seeds_arr]
    draws = [[agent_draws(seq, k, t_max) for seq in run.agents] for run in spawned]
    noise = np.array([[d.initial_noise for d in row] for row in draws])
    uniforms = np.array([[d.uniforms for d in row] for row in draws])  # (B, N, T)
    from experiments.scenarios.honeypot import world_kernels  # numba, as the team's kernels

    tables = world_kernels.tables(world)
    state = dyn.initial(world, batch=len(seeds_arr))
    team = _Team(learner, world, state, noise,
                 sensing.batch_draws(world, [run.world for run in spawned]))
    nan = np.full((len(seeds_arr), n), np.nan)
    rec = _Recorder()
    rec.add(**observe(world, learner, state), reward=nan, max_avg_regret=nan,
            fallback=np.zeros_like(nan, dtype=bool))
    end_tick = np.full(len(seeds_arr), t_max, dtype=np.int64)
    done = np.zeros(len(seeds_arr), dtype=bool)
    for tick in range(t_max):
        headings = team.choose(uniforms[:, :, tick])
        state, passed = world_kernels.step(tables, state, headings)
        info = team.learn(headings, state)
        rec.add(**observe(world, learner, state), reward=info.reward,
                max_avg_regret=info.max_avg_regret, fallback=info.fallback)
        finished = passed & ~done
        end_tick[finished] = tick + 1
        done |= finished
        if done.all():
            break
    arrays = rec.stacked()
    return Trace(dt_s=world.dt_s, n_headings=k, seeds=seeds_arr, end_tick=end_tick, **arrays)  # type: ignore[arg-type]
