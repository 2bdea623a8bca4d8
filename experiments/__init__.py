"""Experiments: configs, the in-process runner, Table 1, figures and the CLI."""

from experiments.config import SCHEMES, ExperimentConfig, load_config
from experiments.inprocess import Trace, run_inprocess
from experiments.metrics import EpisodeMetrics, episode_metrics, summarise

__all__ = [
    "SCHEMES",
    "EpisodeMetrics",
    "ExperimentConfig",
    "Trace",
    "episode_metrics",
    "load_config",
    "run_inprocess",
    "summarise",
]
