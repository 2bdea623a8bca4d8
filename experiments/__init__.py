"""Running experiments with decoynet: the configuration (:class:`ExperimentConfig`), the
scenario plug-in (:class:`Scenario`; the built-in scenarios live in
:mod:`experiments.scenarios`), the launcher of a run's processes, sweeps, replays, the
watcher, the nemesis and the command line."""

from experiments.config import ExperimentConfig, load_config
from experiments.scenarios import NoParams, Scenario, ScenarioError, resolve

__all__ = ["ExperimentConfig", "NoParams", "Scenario", "ScenarioError", "load_config",
           "resolve"]
