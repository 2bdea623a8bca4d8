"""Any PettingZoo ``ParallelEnv`` as a :class:`~world.protocol.World`.

The environment is made from ``"module:attribute"`` (a factory such as
``mpe2.simple_spread_v4:parallel_env``) with keyword arguments. Its ``possible_agents``, in
order, are decoynet's agents ``0 … N−1``. Each agent is told its own observation (flattened
to float64), its last reward and whether it is done; nothing of the others. An agent whose
action is late or missing takes ``missing_action`` (a discrete space) or zeros (a box).
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field

from comms.errors import UsageError
from comms.payload import Field as PayloadField
from comms.payload import Payload, Schema

SCHEMA_NAME = "pettingzoo"
SCHEMA_VERSION = 2  # 2: the agents report the reward they acted on as reward_seen


def import_object(spec: str) -> Any:
    """The object that ``"package.module:attribute"`` names; a UsageError (a ValueError)
    if none."""
    module, _, attribute = spec.partition(":")
    if not module or not attribute:
        raise UsageError(f"{spec!r} is not 'package.module:attribute'")
    try:
        return getattr(importlib.import_module(module), attribute)
    except ImportError as exc:
        raise UsageError(f"cannot import {module} (for {spec!r}): {exc}") from exc
    except AttributeError as exc:
        raise UsageError(f"{module} has no attribute {attribute!r}") from exc


class PettingZooParams(BaseModel):
    """Which environment, made how."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    env: str = Field("mpe2.simple_spread_v4:parallel_env",
                     description="the ParallelEnv factory, package.module:attribute")
    kwargs: dict[str, Any] = Field(default_factory=dict, description="its keyword arguments")
    missing_action: int = Field(0, ge=0, description="discrete: a late agent's action")
    dt_s: float = Field(0.1, gt=0.0, description="simulated seconds per step (real time)")

    def make(self) -> Any:
        """A new environment."""
        return import_object(self.env)(**self.kwargs)

    @property
    def n_agents(self) -> int:
        """One decoynet agent per possible agent of the environment."""
        return len(_spaces(self)[0])


def _spaces(params: PettingZooParams) -> tuple[list[str], list[Any], list[Any]]:
    env = params.make()
    try:
        names = list(env.possible_agents)
        return (names, [env.observation_space(a) for a in names],
                [env.action_space(a) for a in names])
    finally:
        env.close()


def _discrete(space: Any) -> int | None:
    """The number of actions of a discrete space, else None."""
    n = getattr(space, "n", None)
    return None if n is None else int(n)


def schema(params: PettingZooParams) -> Schema:
    """The payloads of the environment ``params`` makes."""
    _, _, actions = _spaces(params)
    sizes = [_discrete(a) for a in actions]
    action = (PayloadField("i", (), 0, max(s or 0 for s in sizes)) if all(sizes)
              else PayloadField("f", None))
    obs = PayloadField("f", None)
    return Schema(
        name=SCHEMA_NAME, version=SCHEMA_VERSION,
        obs={"obs": obs, "reward": PayloadField("f"), "done": PayloadField("b")},
        action={"action": action}, share={"obs": obs}, report={"reward_seen": PayloadField("f")},
        record={"reward": PayloadField("f"), "return": PayloadField("f"),
                "done": PayloadField("b")},
    )


class PettingZooWorld:
    """One episode at a time of a ParallelEnv."""

    def __init__(self, params: PettingZooParams) -> None:
        self.params = params
        self.env = params.make()
        self.names = list(self.env.possible_agents)
        self.schema = schema(params)
        self.n_agents = len(self.names)
        self.dt_s = params.dt_s
        self._tick = 0
        self._obs: dict[str, Any] = {}
        self._reward = np.zeros(self.n_agents)
        self._return = np.zeros(self.n_agents)
        self._done = np.zeros(self.n_agents, dtype=bool)

    @property
    def tick(self) -> int:
        """Steps since the reset."""
        return self._tick

    def reset(self, seed: int) -> None:
        """``env.reset(seed=seed)``."""
        self._obs, _ = self.env.reset(seed=seed)
        self._tick = 0
        self._reward[:] = 0.0
        self._return[:] = 0.0
        self._done[:] = False

    def observe(self, agent: int) -> Payload:
        """The agent's own observation, last reward and whether it is done."""
        obs = self._obs.get(self.names[agent])
        flat = np.zeros(0) if obs is None else np.asarray(obs, dtype=np.float64).ravel()
        return {"obs": flat, "reward": float(self._reward[agent]),
                "done": bool(self._done[agent])}

    def _action(self, i: int, action: Payload | None) -> Any:
        space = self.env.action_space(self.names[i])
        n = _discrete(space)
        if action is None:
            return min(self.params.missing_action, n - 1) if n else np.zeros(
                space.shape, dtype=space.dtype)
        if n:
            return min(int(action["action"]), n - 1)
        value = np.asarray(action["action"], dtype=space.dtype).reshape(space.shape)
        return np.clip(value, space.low, space.high)

    def step(self, actions: Sequence[Payload | None]) -> None:
        """One ``env.step`` with the actions of the agents still live."""
        live = set(self.env.agents)
        joint = {name: self._action(i, a) for i, (name, a) in
                 enumerate(zip(self.names, actions, strict=True)) if name in live}
        self._obs, rewards, terms, truncs, _ = self.env.step(joint)
        for i, name in enumerate(self.names):
            self._reward[i] = float(rewards.get(name, 0.0))
            self._done[i] |= bool(terms.get(name, False) or truncs.get(name, False))
        self._return += self._reward
        self._tick += 1

    def done(self) -> bool:
        """Every agent terminated or truncated."""
        return not self.env.agents or bool(self._done.all())

    def record(self) -> dict[str, NDArray[np.generic]]:
        """Each agent's last reward, its return so far and whether it is done."""
        return {"reward": self._reward.copy(), "return": self._return.copy(),
                "done": self._done.copy()}
