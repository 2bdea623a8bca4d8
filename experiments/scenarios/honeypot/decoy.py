"""The decoy learner: Algorithm 1 on the Honeypot Ambush, as pure batched functions.

Arrays have shape ``(B, M, K)``: ``B`` episodes (seeds), the ``M`` agents this call learns
for (all ``N`` in the in-process runner, one in a decoy process) and ``K`` headings. Each
agent computes its own counterfactual rewards and regrets from the team state it knows, a
:class:`~experiments.scenarios.honeypot.dynamics.WorldState`; nothing global decides for it.

One tick for agent i (SCENARIO, "One step"):

1. :func:`choose` samples ``aᵢ`` from the policy over the action set ``Aᵢ``;
2. the world steps;
3. :func:`learn` computes ``Uᵢ(θ, a₋ᵢ)`` for every heading θ in one vectorised evaluation
   (eq. (2), or the baseline's own miss distance), the regrets ``Rᵢ(θ) = Uᵢ(θ, a₋ᵢ) −
   Uᵢ(a)``, the update of eq. (4), the next action set (turn window and range gate,
   Algorithm 1 step 6) and the next policy (step 7).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from agents.regret import (
    F64,
    Mask,
    discounted_update,
    instant_regret,
    matching_weights,
    pick,
    sample,
)
from experiments.scenarios.honeypot.dynamics import (
    Propagation,
    WorldState,
    advance_ship,
    ft_steps,
    miss,
    propagate,
    ship_in_fov,
    ship_velocity,
)
from experiments.scenarios.honeypot.geometry import miss_distance, norm, range_gate
from experiments.scenarios.honeypot.learner_params import LearnerParams
from experiments.scenarios.honeypot.world_params import WorldParams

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
    """Diagnostics of one :func:`learn` call, each ``(B, M)``.

    Attributes:
        reward: the reward actually received, ``Uᵢ(a)``.
        max_avg_regret: the largest average regret R̄(θ) over the new action set (negative
            when every heading there did worse on average than the ones played).
        fallback: whether the new policy is the argmin-|D| fallback.
    """

    reward: F64
    max_avg_regret: F64
    fallback: Mask


def lookahead(params: WorldParams, state: WorldState, agents: I64) -> Propagation:
    """Agents' FTs and attackers one step ahead of ``state`` for every heading.

    Returns arrays of shape ``(B, M, K, ...)``.
    """
    return propagate(
        params,
        state.ft[:, agents, None, :],
        state.attacker[:, agents, None, :],
        state.gamma[:, agents, None],
        state.los[:, agents, None],
        ft_steps(params)[agents],
    )


def turn_mask(params: WorldParams, heading: I64, agents: I64 | None = None) -> Mask:
    """Headings within each decoy's turn limit of ``heading`` ``(..., M)`` (Algorithm 1
    step 6, first line); ``agents`` are the decoys along its last axis (None: all)."""
    k = params.n_headings
    diff = np.remainder(np.arange(k) - heading[..., None], k)
    if params.turn_limits_deg is None:
        window: I64 | int = params.turn_window
    else:
        windows = params.turn_windows
        window = (windows if agents is None else windows[agents])[:, None]
    result: Mask = np.minimum(diff, k - diff) <= window
    return result


def gate_offsets(params: WorldParams, state: WorldState, look: Propagation) -> F64:
    """One-step look-ahead range gate ``D(θ) = ‖pₘ′(θ) − pᵢ′(θ)‖ − ‖pₘ′(θ) − p_s′‖``.

    ``′`` marks positions one tick after ``state`` (SCENARIO step 7; the paper's
    Algorithm 1 writes ``p_s`` in both terms, a typo).
    """
    ship_next, _ = advance_ship(params, state.ship, state.honeypot)
    return range_gate(ship_next[:, None, None, :], look.attacker, look.ft)


def action_set(
    params: WorldParams, state: WorldState, agents: I64, gate: F64
) -> tuple[Mask, I64]:
    """The feasible set for the next action and the fallback heading (argmin |D|).

    A heading is feasible if it is within the turn window of the current heading and,
    while the HVA is inside the attacker's field of view, its range gate holds
    (two-sided ``|D| ≤ λ`` or one-sided ``D ≤ λ``). When nothing is feasible, the set is
    the turn-feasible heading with the smallest ``|D|``.
    """
    turn = turn_mask(params, state.ft_heading[:, agents], agents)
    fov = ship_in_fov(params, state)[:, agents]
    d = gate if params.gate_sides == "one_sided" else np.abs(gate)
    gate_ok = (d <= params.gate_m) | ~fov[..., None]
    feasible = turn & gate_ok
    some: Mask = np.any(feasible, axis=-1)
    abs_d = np.abs(gate)
    allowed = np.where(some[..., None], feasible, turn)
    fallback = np.argmin(np.where(allowed, abs_d, np.inf), axis=-1).astype(np.int64)
    onehot = np.arange(params.n_headings) == fallback[..., None]
    return np.where(some[..., None], feasible, onehot), fallback


def _others_min(values: F64, agents: I64) -> F64:
    """``min_{j ≠ i} values[:, j]`` for each ``i`` in ``agents`` (``+inf`` when N = 1)."""
    excluded = agents[:, None] == np.arange(values.shape[1])[None, :]
    result: F64 = np.where(excluded[None], np.inf, values[:, None, :]).min(axis=-1)
    return result


def _others_max_separation(ft: F64, agents: I64) -> F64:
    """``max_{j,k ≠ i} ‖p_j − p_k‖`` for each ``i`` in ``agents``, in O(N²) per episode.

    Only the two FTs of the widest pair can change the answer when left out.
    """
    b, n = ft.shape[:2]
    pair = norm(ft[:, :, None, :] - ft[:, None, :, :])
    flat = pair.reshape(b, n * n)
    best = np.argmax(flat, axis=-1)
    widest = flat[np.arange(b), best]
    ends = (best // n, best % n)
    nodes = np.arange(n)

    def without(node: I64) -> F64:
        gone = nodes[None, :] == node[:, None]
        kept: F64 = np.where(gone[:, :, None] | gone[:, None, :], 0.0, pair).max(axis=(1, 2))
        return kept

    result: F64 = widest[:, None]  # (B, 1), widened to (B, M) by the first np.where below
    for end in ends:  # the two ends of the widest pair, not a loop over agents
        result = np.where(agents[None, :] == end[:, None], without(end)[:, None], result)
    return result


def _max_sq_distance_to_others(own: F64, ft: F64, agents: I64) -> F64:
    """``max_{j ≠ i} ‖own_i(θ) − p_j‖²`` ``(B, M, K)`` for agent i's FT under every heading
    θ (``own``, ``(B, M, K, 2)``) and the others' FTs ``ft`` ``(B, N, 2)``.

    The max of the squared distances, then one square root by the caller: exact (sqrt is
    monotone). Two layouts of the same arithmetic, so the choice never changes a value: a
    big batch loops over the N peers on ``(B, M, K)`` arrays (eight times faster than one
    4-D array there); a single decoy's few elements take one 4-D array (fewer calls).
    """
    others = agents[:, None] != np.arange(ft.shape[1])[None, :]  # (M, N)
    if own[..., 0].size <= 64:
        dx = own[..., 0][..., None] - ft[:, None, None, :, 0]
        dy = own[..., 1][..., None] - ft[:, None, None, :, 1]
        small: F64 = np.where(others[None, :, None, :], dx * dx + dy * dy, 0.0).max(axis=-1)
        return small
    ox, oy = np.ascontiguousarray(own[..., 0]), np.ascontiguousarray(own[..., 1])
    best = np.zeros(ox.shape)
    for j in range(ft.shape[1]):
        dx = ox - ft[:, None, None, j, 0]
        dy = oy - ft[:, None, None, j, 1]
        dx *= dx
        dy *= dy
        dx += dy
        dx[:, ~others[:, j], :] = 0.0
        np.maximum(best, dx, out=best)
    return best


def payoffs(
    learner: LearnerParams, params: WorldParams, state_next: WorldState, look: Propagation,
    agents: I64,
) -> F64:
    """Counterfactual rewards ``Uᵢ(θ, a₋ᵢ)`` for every heading θ ``(B, M, K)``.

    Cooperative (eq. (2)):
    ``Uᵢ = min_j d_j − w1·max_{j,k} r_jk − w2·ℓᵢ``, with agent i's FT and attacker
    re-propagated under θ and everyone else as they are in ``state_next``.
    Non-cooperative baseline: ``Uᵢ = dᵢ`` (own miss distance only).

    Args:
        learner: learner parameters (reward, weights, miss model).
        params: world parameters.
        state_next: the team state after the joint action.
        look: the agents' look-ahead from the state before the step (:func:`lookahead`).
        agents: agent indices ``(M,)``.
    """
    ship = state_next.ship[:, None, None, :]
    own_miss = miss_distance(
        learner.miss_model, ship, ship_velocity(params), look.attacker, look.gamma,
        params.attacker_speed_mps, look.ft,
    )
    if learner.reward == "non_cooperative":
        return own_miss
    d_all = miss(params, learner.miss_model, state_next)
    min_miss = np.minimum(own_miss, _others_min(d_all, agents)[..., None])
    own_sep = np.sqrt(_max_sq_distance_to_others(look.ft, state_next.ft, agents))
    max_sep = np.maximum(own_sep, _others_max_separation(state_next.ft, agents)[..., None])
    to_honeypot = norm(look.ft - state_next.honeypot[:, None, None, :])
    reward: F64 = min_miss - learner.w1 * max_sep - learner.w2 * to_honeypot
    return reward


def realised_rewards(learner: LearnerParams, params: WorldParams, before: WorldState,
                     after: WorldState) -> F64:
    """Each decoy's reward at the heading it played, ``(B, N)``: eq. (2) (or the baseline's
    own miss distance) at the state the joint action produced, :func:`payoffs` taken at
    ``after.ft_heading`` from the look-ahead of ``before``."""
    agents = np.arange(after.ft.shape[1])
    u = payoffs(learner, params, after, lookahead(params, before, agents), agents)
    rewards: F64 = np.take_along_axis(u, after.ft_heading[..., None], axis=-1)[..., 0]
    return rewards


def _next_policy(
    learner: LearnerParams,
    params: WorldParams,
    state: WorldState,
    agents: I64,
    regret: F64,
    count: F64,
    instant: F64 | None,
) -> tuple[Propagation, F64, Mask, F64, F64, F64, Mask]:
    look = lookahead(params, state, agents)
    gate = gate_offsets(params, state, look)
    aset, fallback = action_set(params, state, agents, gate)
    if learner.regret_domain == "action_set":
        regret = np.where(aset, regret, 0.0)
        count = np.where(aset, count, 0.0)
    weights = matching_weights(regret, aset)
    positive: Mask = np.any(weights > 0.0, axis=-1)
    if learner.positive_test == "instant" and instant is not None:
        positive &= np.where(aset, instant, 0.0).max(axis=-1) > 0.0
    onehot = (np.arange(params.n_headings) == fallback[..., None]).astype(np.float64)
    weights = np.where(positive[..., None], weights, onehot)
    return look, gate, aset, weights, regret, count, ~positive


def start(
    learner: LearnerParams,
    params: WorldParams,
    state: WorldState,
    agents: I64,
    initial_noise: F64 | None = None,
) -> DecoyMemory:
    """The learners' memory at t = 0: empty regrets, the initial policy over ``A₁``.

    Args:
        learner: learner parameters.
        params: world parameters.
        state: the initial state.
        agents: agent indices ``(M,)``.
        initial_noise: positive weights ``(B, M, K)`` for a random initial policy
            (``initial_policy = "dirichlet"``); ignored for a uniform one.
    """
    agents = np.asarray(agents, dtype=np.int64)
    zeros = np.zeros((state.batch, agents.size, params.n_headings))
    memory = resume(learner, params, state, agents, zeros, zeros, 0)
    return initial_policy(learner, memory, initial_noise)


def initial_policy(learner: LearnerParams, memory: DecoyMemory,
                   initial_noise: F64 | None) -> DecoyMemory:
    """``memory`` at t = 0 with the initial policy over its action set: uniform, or the
    Dirichlet ``initial_noise`` there (``initial_policy = "dirichlet"``)."""
    if learner.initial_policy == "dirichlet" and initial_noise is not None:
        weights = np.where(memory.action_set, initial_noise, 0.0)
    else:
        weights = memory.action_set.astype(np.float64)
    return replace(memory, weights=weights)


def resume(
    learner: LearnerParams,
    params: WorldParams,
    state: WorldState,
    agents: I64,
    regret: F64,
    count: F64,
    t: int,
) -> DecoyMemory:
    """The memory of learners that rejoin at ``state`` with regrets saved earlier."""
    agents = np.asarray(agents, dtype=np.int64)
    look, gate, aset, weights, regret, count, _ = _next_policy(
        learner, params, state, agents, regret, count, None
    )
    zeros = np.zeros_like(regret)
    return DecoyMemory(
        agents=agents, regret=regret, count=count, t=t, action_set=aset, weights=weights,
        gate=gate, lookahead=look, track=zeros, spread=zeros,
    )


def choose(memory: DecoyMemory, u: F64) -> I64:
    """Sample each agent's heading from its policy (Algorithm 1 step 3), ``u`` in [0, 1)."""
    return sample(memory.weights, u)


def _adaptive_rho(learner: LearnerParams, memory: DecoyMemory, instant: F64, domain: Mask,
                  floor: F64 | float) -> tuple[F64, F64, F64]:
    """ρ chosen from the learner's own regrets: the tracking signal of Trigg & Leach
    (1967, "Exponential smoothing with an adaptive response rate").

    The innovation ``e = R − R̄`` (this step's regrets against their average) is smoothed,
    ``Ē ← (1 − φ)Ē + φe`` and ``Ā ← (1 − φ)Ā + φ|e|``; the signal ``|Ē|/Ā``, summed over the
    regret domain, is near 1 when the regrets drift one way (the stage game has changed:
    forget faster) and small when they only scatter (average longer; φ/(2 − φ) for a sign
    that alternates). ρ is the signal, never below ``floor`` (ρ_t = 1/t). Returns ρ (one
    per agent, broadcast over the headings), Ē and Ā.
    """
    phi = learner.rho_smoothing
    e = np.where(domain, instant - memory.regret, 0.0)
    track = (1.0 - phi) * memory.track + phi * e
    spread = (1.0 - phi) * memory.spread + phi * np.abs(e)
    total = spread.sum(axis=-1)
    signal = np.abs(track).sum(axis=-1) / np.where(total > 0.0, total, 1.0)
    rho: F64 = np.maximum(floor, signal[..., None])
    return rho, track, spread


def learn(
    learner: LearnerParams,
    params: WorldParams,
    memory: DecoyMemory,
    played: I64,
    state_next: WorldState,
) -> tuple[DecoyMemory, StepReport]:
    """Algorithm 1 steps 4–7 after the world stepped with the joint action.

    Args:
        learner: learner parameters.
        params: world parameters.
        memory: the memory the action ``played`` was chosen from.
        played: the headings the agents played ``(B, M)``.
        state_next: the team state after the step, as the agents know it.
    """
    agents = memory.agents
    u = payoffs(learner, params, state_next, memory.lookahead, agents)
    r = instant_regret(u, played)
    domain = memory.action_set if learner.regret_domain == "action_set" else None
    in_domain = np.ones_like(memory.action_set) if domain is None else domain
    count = memory.count + in_domain
    t = memory.t + 1
    track, spread = memory.track, memory.spread
    if learner.rho is not None:
        rho: F64 | float = learner.rho
    elif learner.rho_clock == "global":
        rho = 1.0 / t
    else:
        rho = 1.0 / np.maximum(count, 1.0)
    if learner.rho_adaptive:
        rho, track, spread = _adaptive_rho(learner, memory, r, in_domain, rho)
    where = in_domain
    if learner.decay == "others":
        where = where & (np.arange(params.n_headings) != played[..., None])
    regret = discounted_update(memory.regret, r, rho, where)
    if learner.variant == "rm_plus":
        regret = np.maximum(regret, 0.0)
    look, gate, aset, weights, regret, count, fell_back = _next_policy(
        learner, params, state_next, agents, regret, count, r
    )
    reward = pick(u, played)
    max_avg_regret = np.where(aset, regret, -np.inf).max(axis=-1)
    new = replace(
        memory, regret=regret, count=count, t=t, action_set=aset, weights=weights, gate=gate,
        lookahead=look, track=track, spread=spread,
    )
    return new, StepReport(reward=reward, max_avg_regret=max_avg_regret, fallback=fell_back)
