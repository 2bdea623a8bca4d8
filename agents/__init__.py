"""The agent side of decoynet's runtime: the :class:`Agent` protocol every scenario's
agent follows (with :class:`AgentBase`, what it is called with, :class:`Heard`, and what
it answers, :class:`Decision`), the agent process that hosts agents (:mod:`agents.node`)
and their inboxes (:mod:`agents.inbox`), and the learners any scenario can use: regret
matching for any finite game (:class:`RegretMatcher`, :class:`RegretMatcherPlus`) and the
seeding of a run's randomness (:func:`run_seeds`). No scenario lives here: the built-in
ones are in :mod:`experiments.scenarios`."""

from agents.protocol import Agent, AgentBase, Decision, Heard
from agents.regret import RegretMatcher, RegretMatcherPlus
from agents.seeding import AgentDraws, RunSeeds, agent_draws, run_seeds

__all__ = [
    "Agent",
    "AgentBase",
    "AgentDraws",
    "Decision",
    "Heard",
    "RegretMatcher",
    "RegretMatcherPlus",
    "RunSeeds",
    "agent_draws",
    "run_seeds",
]
