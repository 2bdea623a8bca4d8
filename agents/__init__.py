"""Learners: regret matching for any finite game, and the decoy learner built on it."""

from agents.params import LearnerParams
from agents.regret import RegretMatcher, RegretMatcherPlus
from agents.seeding import AgentDraws, RunSeeds, agent_draws, run_seeds

__all__ = [
    "AgentDraws",
    "LearnerParams",
    "RegretMatcher",
    "RegretMatcherPlus",
    "RunSeeds",
    "agent_draws",
    "run_seeds",
]
