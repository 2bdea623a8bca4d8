"""Seeding: one ``SeedSequence`` per run, spawned per agent, so every run reproduces.

The layout is fixed (a change is a breaking change of every recorded result):
``SeedSequence(seed).spawn(3)`` gives the world, the agents and the links; the agents'
child is spawned once more per agent. Episode ``e`` of a run with seed ``S`` is seeded
``S + e``, so it is the same episode as seed ``S + e`` of ``decoynet table``. An agent
draws its Dirichlet initial-policy noise first, then one uniform per tick, from its own
generator. Never the global ``np.random``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True, slots=True)
class RunSeeds:
    """The spawned seed sequences of one run."""

    world: np.random.SeedSequence
    agents: tuple[np.random.SeedSequence, ...]
    links: np.random.SeedSequence


def run_seeds(seed: int, n_agents: int) -> RunSeeds:
    """Spawn the seed sequences of one episode from its seed."""
    world, agents, links = np.random.SeedSequence(seed).spawn(3)
    return RunSeeds(world=world, agents=tuple(agents.spawn(n_agents)), links=links)


@dataclass(frozen=True, slots=True)
class AgentDraws:
    """Everything random one agent uses in one episode.

    Attributes:
        initial_noise: Dirichlet(1) weights over the headings ``(K,)``.
        uniforms: one uniform in [0, 1) per tick ``(T + 1,)``, for action sampling.
    """

    initial_noise: NDArray[np.float64]
    uniforms: NDArray[np.float64]


def agent_draws(seq: np.random.SeedSequence, n_headings: int, max_ticks: int) -> AgentDraws:
    """Draw an agent's randomness for one episode (ticks ``0 … max_ticks``)."""
    rng = np.random.default_rng(seq)
    noise = rng.dirichlet(np.ones(n_headings))
    return AgentDraws(initial_noise=noise, uniforms=rng.random(max_ticks + 1))
