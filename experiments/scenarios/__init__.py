"""Scenarios: a world, its agents and what a run of them measures, as one plug-in.

A scenario is chosen in the config (``scenario = "honeypot"``): one of the built-in names
(:data:`BUILTIN`), or ``"package.module:attribute"`` naming a :class:`Scenario` in the
user's own code, imported from there; nothing is registered inside decoynet. The runtime
(world and agent processes, comms, the launcher, the recorder, sweeps) runs any of them.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict

from agents.protocol import Agent
from comms.errors import DecoynetError, ScenarioFailed
from comms.payload import Payload
from world.protocol import World

#: The built-in scenarios, by name.
BUILTIN: dict[str, str] = {
    "honeypot": "experiments.scenarios.honeypot.scenario:SCENARIO",
    "matrix": "experiments.scenarios.matrix.scenario:SCENARIO",
    "pettingzoo": "experiments.scenarios.pettingzoo.scenario:SCENARIO",
    "null": "experiments.scenarios.null:SCENARIO",
}


@dataclass(frozen=True)
class Scene:
    """What a scenario draws of a run at one moment, for ``decoynet dashboard``.

    Attributes:
        points: named sets of points on a plane (metres), member ``i`` of a set at index
            ``i`` (agent i's false target, say); drawn as a plan view.
        trails: the names of ``points`` whose members leave a trail over the episode.
        values: named numbers, plotted against the tick.
    """

    points: Mapping[str, Sequence[tuple[float, float]]] = field(default_factory=dict)
    trails: tuple[str, ...] = ()
    values: Mapping[str, float] = field(default_factory=dict)


class NoParams(BaseModel):
    """The parameters of a world or learner that has none."""

    model_config = ConfigDict(frozen=True, extra="forbid")


class ScenarioError(DecoynetError, ValueError):
    """A scenario name that does not resolve to a :class:`Scenario`."""


@dataclass(frozen=True)
class Scenario:
    """A scenario plug-in.

    Attributes:
        name: its name in configs and records.
        world_params: the pydantic model of its ``[world]`` table; its instances have an
            ``n_agents`` (a field or a property).
        learner_params: the pydantic model of its ``[learner]`` table.
        world: makes the world from its parameters.
        agent: makes agent ``i`` from the world's and the learner's parameters.
        metrics: per-episode metrics of a recorded run, from its trace: ``(world params,
            learner params, trace.csv, first seed)`` to one dict per episode (None: the
            trace is the result).
        metric_names: the keys of those dicts that sweeps tabulate and plot.
        notes: lines printed under a run's metrics (the paper's figures, say).
        status: one line of what the agents sense now, for ``decoynet watch``, from each
            agent's latest observation.
        joint_status: one line of what the play so far adds up to, for ``decoynet
            watch``: ``(world params, the joint actions of every complete tick so far)``.
        episode_ticks: the most ticks an episode of these world params plays, for the ETA
            of ``decoynet watch`` (without it, the length of the episodes already played).
        schemes: named overrides of the ``[learner]`` table (the honeypot's: Table 1's),
            for ``decoynet table`` and a sweep's ``scheme`` dimension.
        metric_titles: how the plots of a sweep title some of ``metric_names``.
        batch: the metrics of a run of the paper's network in one process, without
            messages: ``(world params, learner params, seeds)`` to one dict per seed, as
            ``metrics`` gives them (a sweep's ``mode = "inprocess"``; without it, the
            episodes are played in lock-step in memory).
        position: the share field that locates an agent (a 2-vector, in metres), for a
            range-limited topology (``topology.name = "range"``); None: the scenario
            cannot run on one.
        scene: what ``decoynet dashboard`` draws of the run beside its generic panels:
            ``(world params, each agent's latest observation, the joint actions of every
            complete tick of the episode so far)`` to a :class:`Scene` (None: the generic
            panels only).
    """

    name: str
    world_params: type[BaseModel]
    learner_params: type[BaseModel]
    world: Callable[[Any], World]
    agent: Callable[[Any, Any, int], Agent]
    metrics: Callable[[Any, Any, Path, int], list[dict[str, Any]]] | None = None
    metric_names: tuple[str, ...] = ()
    notes: Callable[[Any, Any], list[str]] | None = None
    status: Callable[[dict[int, Payload]], str] | None = None
    joint_status: Callable[[Any, list[dict[int, Payload]]], str] | None = None
    episode_ticks: Callable[[Any], int] | None = None
    schemes: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    metric_titles: Mapping[str, str] = field(default_factory=dict)
    batch: Callable[[Any, Any, list[int]], list[dict[str, Any]]] | None = None
    position: str | None = None
    scene: Callable[[Any, dict[int, Payload], list[dict[int, Payload]]], Scene] | None = None


def resolve(name: str) -> Scenario:
    """The scenario called ``name`` (built-in) or found at ``"module:attribute"``."""
    target = BUILTIN.get(name, name)
    module_name, _, attribute = target.partition(":")
    if not attribute:
        raise ScenarioError(f"unknown scenario {name!r}: use one of {sorted(BUILTIN)} or "
                            "'package.module:attribute'")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name is None or not (module_name + ".").startswith(exc.name + "."):
            raise ScenarioFailed(name, "import", exc) from exc  # it imports what is not here
        raise ScenarioError(f"scenario {name!r}: cannot import {module_name}: {exc} (is "
                            f"its folder on PYTHONPATH?)") from exc
    except Exception as exc:  # anything its module raised as it was imported
        raise ScenarioFailed(name, "import", exc) from exc
    try:
        found = getattr(module, attribute)
    except AttributeError as exc:
        raise ScenarioError(f"scenario {name!r}: {module_name} has no {attribute}") from exc
    if not isinstance(found, Scenario):
        raise ScenarioError(f"scenario {name!r} is a {type(found).__name__}, not an "
                            "experiments.scenarios.Scenario")
    return found
