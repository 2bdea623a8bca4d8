"""Noisy sensing, beyond the paper (its footnote 2 leaves it out: "all measurements ... are
assumed to be noise-free").

Each decoy senses the HVA's position and its own attacker's position, heading γ and line of
sight λ with independent Gaussian noise (``world.sensing_sigma_m`` on each coordinate,
``world.sensing_sigma_deg`` on each angle), drawn afresh at every tick; its own FT, which it
generates, and the honeypot, which the team chose, it knows exactly. What it shares of its
attacker is what it sensed, so each decoy's picture of the team is its own: the HVA as it
sensed it, every attacker as that attacker's decoy sensed it. The world moves on the true
state and records it; the metrics are the truth's.

The draws come from the world's child of the episode's seed (:mod:`agents.seeding`), one
``(T + 1, N, 6)`` array per episode, so the world process and the batch runner sense alike.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from experiments.scenarios.honeypot.dynamics import WorldState
from experiments.scenarios.honeypot.world_params import WorldParams

F64 = NDArray[np.float64]

#: What the noise falsifies, in the order of a noise array's last axis.
NOISY: tuple[str, ...] = ("ship_x", "ship_y", "attacker_x", "attacker_y", "gamma", "los")


def draws(params: WorldParams, seq: np.random.SeedSequence) -> F64 | None:
    """The sensing noise of one episode ``(T + 1, N, 6)`` (:data:`NOISY`), or None when the
    decoys sense exactly (the paper's)."""
    return _scaled(params, seq) if params.noisy_sensing else None


def batch_draws(params: WorldParams, seqs: Sequence[np.random.SeedSequence]) -> F64 | None:
    """:func:`draws` of a batch of episodes ``(B, T + 1, N, 6)``, or None."""
    if not params.noisy_sensing:
        return None
    return np.stack([_scaled(params, seq) for seq in seqs])


def _scaled(params: WorldParams, seq: np.random.SeedSequence) -> F64:
    m, rad = params.sensing_sigma_m, math.radians(params.sensing_sigma_deg)
    z = np.random.default_rng(seq).standard_normal((params.max_ticks + 1, params.n_agents, 6))
    scaled: F64 = z * np.array([m, m, m, m, rad, rad])
    return scaled


def sensed(ship: F64, attacker: F64, gamma: F64, los: F64, noise: F64
           ) -> tuple[F64, F64, F64, F64]:
    """What a decoy senses of the HVA ``ship`` and of its attacker (position, γ, λ) with
    ``noise`` ``(..., 6)`` (:data:`NOISY`): one decoy's scalars, or a whole batch's arrays,
    by the same additions."""
    return (ship + noise[..., 0:2], attacker + noise[..., 2:4], gamma + noise[..., 4],
            los + noise[..., 5])


def views(state: WorldState, noise: F64) -> list[WorldState]:
    """The team as each decoy knows it in lock-step, with this tick's ``noise``
    ``(B, N, 6)``: the HVA as that decoy sensed it, each attacker as its own decoy sensed it
    (and shared), the FTs as they are."""
    ship, attacker, gamma, los = sensed(state.ship[:, None, :], state.attacker, state.gamma,
                                        state.los, noise)
    return [WorldState(tick=state.tick, ship=ship[:, i], honeypot=state.honeypot,
                       ft=state.ft, ft_heading=state.ft_heading, attacker=attacker,
                       gamma=gamma, los=los) for i in range(state.n_agents)]
