"""The honeypot's learning schemes: Table 1's three and one beyond the paper, as overrides
of its ``[learner]`` table, and the paper's figures of Table 1."""

from __future__ import annotations

from typing import Any

#: The three schemes of Table 1, as overrides of the learner parameters.
SCHEMES: dict[str, dict[str, Any]] = {
    "non_cooperative": {"reward": "non_cooperative", "rho": None, "rho_adaptive": False},
    "rm_rho_1_over_t": {"reward": "cooperative", "rho": None, "rho_adaptive": False},
    "rm_rho_0.95": {"reward": "cooperative", "rho": 0.95, "rho_adaptive": False},
    # Beyond the paper: ρ chosen online from the regrets (Trigg & Leach's tracking signal).
    "rm_rho_adaptive": {"reward": "cooperative", "rho": None, "rho_adaptive": True},
}
#: The schemes of the paper's Table 1 (``decoynet table`` runs these unless told).
PAPER_SCHEMES: tuple[str, ...] = ("non_cooperative", "rm_rho_1_over_t", "rm_rho_0.95")

def scheme_of(learner: Any) -> str:
    """The name of Table 1's scheme ``learner`` is, or ``"custom learner"``."""
    for name, fields in SCHEMES.items():
        if all(getattr(learner, k, object()) == v for k, v in fields.items()):
            return name
    return "custom learner"


#: The paper's Table 1: (reached, time mean, time std, miss mean, miss std, sep mean, sep std).
PAPER_TABLE1: dict[str, dict[str, float | None]] = {
    "non_cooperative": {
        "time_mean": None, "time_std": None, "miss_mean": 843.5, "miss_std": 2.1,
        "sep_mean": 481.6, "sep_std": 1.7,
    },
    "rm_rho_1_over_t": {
        "time_mean": 44.5, "time_std": 0.8, "miss_mean": 461.9, "miss_std": 6.5,
        "sep_mean": 81.3, "sep_std": 2.8,
    },
    "rm_rho_0.95": {
        "time_mean": 42.7, "time_std": 0.7, "miss_mean": 470.6, "miss_std": 8.3,
        "sep_mean": 98.3, "sep_std": 2.1,
    },
}
