"""PettingZoo, both ways.

* :func:`parallel_env` is the honeypot as a PettingZoo ``ParallelEnv`` (the conventional
  factory: ``scenario.parallel_env(**overrides)``, ``overrides`` being
  ``[world]`` fields), each decoy's reward eq. (2) of the paper at the state its joint
  action produced.
* :data:`SCENARIO` serves any ``ParallelEnv`` as a decoynet world (``scenario =
  "pettingzoo"``, ``[world] env = "mpe2.simple_spread_v4:parallel_env"``), each of its
  agents a decoynet agent running a policy of the user's, with the same processes,
  topologies and faults as any scenario.

``pettingzoo`` is the optional extra ``decoynet[pettingzoo]``.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from experiments.scenarios import Scenario
from experiments.scenarios.honeypot import dynamics as dyn
from experiments.scenarios.honeypot.learner_params import LearnerParams
from experiments.scenarios.honeypot.world import HoneypotWorld
from experiments.scenarios.honeypot.world_params import WorldParams
from experiments.scenarios.pettingzoo.agent import PolicyAgent, PolicyParams
from experiments.scenarios.pettingzoo.world import PettingZooParams, PettingZooWorld

_OBS = ("ship", "honeypot", "ft", "heading", "attacker", "gamma", "los")


class HoneypotParallelEnv(ParallelEnv):  # type: ignore[misc]
    """The Honeypot Ambush with PettingZoo's parallel API.

    Agents ``decoy_0 … decoy_{N-1}``; an action is a heading index; an observation is what
    the decoy senses, ``[ship x, y, honeypot x, y, FT x, y, heading, attacker x, y, γ, λ]``.
    An episode terminates when every attacker has passed its FT and is truncated at
    ``max_time_s``.
    """

    metadata: ClassVar[dict[str, Any]] = {"name": "decoynet_honeypot_v0", "render_modes": []}

    def __init__(self, world: WorldParams, learner: LearnerParams) -> None:
        self.params, self.learner = world, learner
        self.world = HoneypotWorld(world)
        self.possible_agents = [f"decoy_{i}" for i in range(world.n_agents)]
        self.agents: list[str] = []
        self.render_mode = None
        # One space object per agent, as PettingZoo asks.
        self._obs_spaces = {a: spaces.Box(-np.inf, np.inf, shape=(11,), dtype=np.float64)
                            for a in self.possible_agents}
        self._action_spaces = {a: spaces.Discrete(world.n_headings)
                               for a in self.possible_agents}

    def observation_space(self, agent: str) -> spaces.Box:
        return self._obs_spaces[agent]

    def action_space(self, agent: str) -> spaces.Discrete:
        return self._action_spaces[agent]

    def _observations(self) -> dict[str, np.ndarray]:
        out = {}
        for i, name in enumerate(self.agents):
            o = self.world.observe(i)
            out[name] = np.concatenate([np.atleast_1d(np.asarray(o[k], dtype=np.float64))
                                        for k in _OBS])
        return out

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        self.world.reset(seed or 0)
        self.agents = list(self.possible_agents)
        return self._observations(), {a: {} for a in self.agents}

    def step(self, actions: dict[str, Any]) -> tuple[Any, Any, Any, Any, Any]:
        from experiments.scenarios.honeypot.learner_kernels import (
            realised_rewards,  # numba: loaded, as the world's kernels, by whoever steps the env
        )

        before = self.world.state
        self.world.step([None if f"decoy_{i}" not in actions else
                         {"heading": int(actions[f"decoy_{i}"])}
                         for i in range(self.params.n_agents)])
        # Eq. (2) as the decoys' learner computes it, at the heading each played.
        realised = realised_rewards(self.learner, self.params, before, self.world.state)[0]
        rewards = {a: float(r) for a, r in zip(self.agents, realised, strict=True)}
        passed = bool(dyn.attackers_passed(self.params, self.world.state).all())
        truncated = self.world.tick >= self.params.max_ticks and not passed
        obs = self._observations()
        terms = {a: passed for a in self.agents}
        truncs = {a: truncated for a in self.agents}
        infos: dict[str, dict[str, Any]] = {a: {} for a in self.agents}
        if passed or truncated:
            self.agents = []
        return obs, rewards, terms, truncs, infos


def parallel_env(**overrides: Any) -> HoneypotParallelEnv:
    """The honeypot as a ``ParallelEnv``; ``overrides`` are ``[world]`` fields, and
    ``learner`` a table of ``[learner]`` fields (the reward's weights and model)."""
    learner = LearnerParams.model_validate(overrides.pop("learner", {}))
    return HoneypotParallelEnv(WorldParams.model_validate(overrides), learner)


METRICS: tuple[str, ...] = ("mean_return", "steps")


def metrics(world: PettingZooParams, learner: PolicyParams, trace: Path,
            first_seed: int) -> list[dict[str, Any]]:
    """Per episode: the agents' mean return and the steps taken."""
    last: dict[int, dict[int, tuple[int, float]]] = {}
    with trace.open(encoding="utf-8", newline="") as fh:
        for row in csv.DictReader(fh):
            episode = last.setdefault(int(row["episode"]), {})
            episode[int(row["agent"])] = (int(row["tick"]), float(row["return"]))
    return [{"mean_return": float(np.mean([r for _, r in agents.values()])),
             "steps": max(t for t, _ in agents.values())} for _, agents in sorted(last.items())]


SCENARIO = Scenario(
    name="pettingzoo",
    world_params=PettingZooParams,
    learner_params=PolicyParams,
    world=PettingZooWorld,
    agent=PolicyAgent,
    metrics=metrics,
    metric_names=METRICS,
)
