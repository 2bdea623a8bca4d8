"""What the decoy learner (Algorithm 1 on the Honeypot Ambush) carries and reports.

Arrays have shape ``(B, M, K)``: ``B`` episodes (seeds), the ``M`` agents a call learns
for (all ``N`` in the in-process runner, one in a decoy process) and ``K`` headings. Each
agent computes its own counterfactual rewards and regrets from the team state it knows, a
:class:`~experiments.scenarios.honeypot.dynamics.WorldState`; nothing global decides for it.
The learner itself is :mod:`~experiments.scenarios.honeypot.learner_kernels`; this module
holds its types only, so that a process can name them without loading numba.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from agents.regret import F64, Mask
from experiments.scenarios.honeypot.dynamics import Propagation

I64 = NDArray[np.int64]


@dataclass(frozen=True, slots=True)
class DecoyMemory:
    """What a team of ``M`` decoy learners carries from one tick to the next.

    Attributes:
        agents: the agent indices ``(M,)`` this memory learns for.
        regret: average regrets ``R̄`` ``(B, M, K)``.
        count: updates of each heading since it entered the regret domain ``(B, M, K)``.
        t: updates so far.
        action_set: the feasible set ``Aᵢ`` the next action is drawn from ``(B, M, K)``.
        weights: the unnormalised policy over ``Aᵢ`` ``(B, M, K)``.
        gate: the look-ahead range-gate offsets ``D(θ)`` ``(B, M, K)``.
        lookahead: each agent's FT and attacker one step ahead for every heading.
        track: adaptive ρ: the smoothed regret innovation Ē ``(B, M, K)``.
        spread: adaptive ρ: the smoothed absolute innovation Ā ``(B, M, K)``.
    """

    agents: I64
    regret: F64
    count: F64
    t: int
    action_set: Mask
    weights: F64
    gate: F64
    lookahead: Propagation
    track: F64
    spread: F64


@dataclass(frozen=True, slots=True)
class StepReport:
    """Diagnostics of one learning step, each ``(B, M)``.

    Attributes:
        reward: the reward actually received, ``Uᵢ(a)``.
        max_avg_regret: the largest average regret R̄(θ) over the new action set (negative
            when every heading there did worse on average than the ones played).
        fallback: whether the new policy is the argmin-|D| fallback.
    """

    reward: F64
    max_avg_regret: F64
    fallback: Mask
