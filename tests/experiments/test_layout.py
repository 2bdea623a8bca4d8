"""The runtime knows no scenario: importing it loads none (nor numba), and what a scenario
must declare for the runtime is checked when the run is configured."""

from __future__ import annotations

import subprocess
import sys

import pytest
from pydantic import ValidationError

from experiments.config import ExperimentConfig

RUNTIME = ("world.node", "agents.node", "comms.zenoh_transport", "experiments.processes",
           "experiments.sweep", "experiments.replay", "experiments.watch",
           "experiments.chaos", "experiments.cli", "experiments.dashboard",
           "experiments.dashboard_page", "world", "agents", "comms", "experiments")


def test_the_runtime_imports_no_scenario() -> None:
    code = ("import sys\n" + "".join(f"import {m}\n" for m in RUNTIME) +
            "print(sorted(m for m in sys.modules if m == 'numba' or "
            "m.startswith('experiments.scenarios.')))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=60, check=True)
    assert done.stdout.strip() == "[]", done.stdout


def test_a_range_topology_needs_the_scenario_s_position_field() -> None:
    network = {"topology": {"name": "range", "radius_m": 500.0}}
    assert ExperimentConfig.model_validate({"network": network}).plugin.position == "position"
    with pytest.raises(ValidationError, match=r"scenario 'null' declares none"):
        ExperimentConfig.model_validate({"scenario": "null", "network": network})


def test_schemes_are_the_scenario_s() -> None:
    from experiments.errors import ConfigError

    honeypot = ExperimentConfig().with_scheme("rm_rho_1_over_t")
    assert honeypot.learner.rho is None and honeypot.learner.reward == "cooperative"
    matrix = ExperimentConfig.model_validate({"scenario": "matrix"})
    with pytest.raises(ConfigError, match=r"scenario 'matrix'; its schemes: none"):
        matrix.with_scheme("rm_rho_0.95")
