"""The NumPy statement of the Honeypot Ambush's step and of its decoy learner: the
reference the compiled kernels (:mod:`world_kernels`, :mod:`learner_kernels`) are tested
against, written as the paper and SCENARIO state them, array by array.

Nothing in decoynet runs this: a world process, a decoy process and the in-process
runner run the kernels. The tests compare the two (:func:`assert_close`) one step at a
time from the same input, so that their equality does not depend on the order in which
NumPy or numba sum an array.

The step (SCENARIO, "One step", items 2–3): the HVA and the honeypot move North; each FT
moves ``pᵢ ← pᵢ + Δt·v·(cos aᵢ, sin aᵢ)``; each attacker responds to its FT's new position
by discrete pure PN, ``λ⁺ = atan2(pᵢ(t+1) − pₘ(t))``, ``γ ← γ + N·wrap(λ⁺ − λ)``,
``pₘ ← pₘ + Δt·Vₘ·(cos γ, sin γ)``.

One learning tick for agent i: :func:`choose` samples ``aᵢ`` from the policy over ``Aᵢ``;
the world steps; :func:`learn` computes ``Uᵢ(θ, a₋ᵢ)`` for every heading θ (eq. (2), or the
baseline's own miss distance), the regrets ``Rᵢ(θ) = Uᵢ(θ, a₋ᵢ) − Uᵢ(a)`` (eq. (3)), the
update of eq. (4), the next action set (Algorithm 1 step 6) and the next policy (step 7).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from agents.regret import (
    F64,
    Mask,
    discounted_update,
    instant_regret,
    matching_weights,
    pick,
    sample,
)
from experiments.scenarios.honeypot.decoy import I64, DecoyMemory, StepReport
from experiments.scenarios.honeypot.dynamics import (
    Propagation,
    WorldState,
    ft_steps,
    miss,
    ship_in_fov,
    ship_velocity,
)
from experiments.scenarios.honeypot.geometry import miss_distance, norm, range_gate, unit, wrap
from experiments.scenarios.honeypot.learner_kernels import initial_policy
from experiments.scenarios.honeypot.learner_params import LearnerParams
from experiments.scenarios.honeypot.world_params import WorldParams


def propagate(
    params: WorldParams, ft: F64, attacker: F64, gamma: F64, los: F64, ft_step: F64
) -> Propagation:
    """Move FTs by ``ft_step`` and let their attackers respond by pure PN.

    The same arithmetic serves the real step (one heading per FT) and the counterfactual
    (every heading per FT, broadcast on a trailing axis), so that the counterfactual of the
    heading actually played is bit-identical to what happened.

    Args:
        params: world parameters.
        ft: FT positions ``(..., 2)``.
        attacker: attacker positions ``(..., 2)``.
        gamma: attacker headings ``(...)``.
        los: attacker lines of sight ``(...)``.
        ft_step: FT displacement ``(..., 2)``, broadcastable against ``ft``.
    """
    ft_new = ft + ft_step
    rel = ft_new - attacker
    los_new = np.arctan2(rel[..., 1], rel[..., 0])
    gamma_new = gamma + params.nav_constant * wrap(los_new - los)
    att_new = attacker + (params.dt_s * params.attacker_speed_mps) * unit(gamma_new)
    return Propagation(ft=ft_new, attacker=att_new, gamma=gamma_new, los=los_new)


def propagate_all_headings(params: WorldParams, state: WorldState) -> Propagation:
    """Every FT and attacker one step ahead for every heading: arrays ``(B, N, K, ...)``."""
    return propagate(
        params,
        state.ft[:, :, None, :],
        state.attacker[:, :, None, :],
        state.gamma[:, :, None],
        state.los[:, :, None],
        ft_steps(params),
    )


def advance_ship(params: WorldParams, ship: F64, honeypot: F64) -> tuple[F64, F64]:
    """The HVA and the honeypot one tick later (both move due North)."""
    ds = params.dt_s * params.ship_speed_mps
    ship_new = ship + np.array([0.0, ds])
    hp_new = honeypot + np.array([0.0, ds * params.honeypot_speed_factor])
    return ship_new, hp_new


def step(params: WorldParams, state: WorldState, headings: I64) -> WorldState:
    """Advance every episode one tick with FT heading indices ``headings`` ``(B, N)``."""
    headings = np.asarray(headings, dtype=np.int64)
    moved = propagate(
        params, state.ft, state.attacker, state.gamma, state.los,
        ft_steps(params)[np.arange(state.n_agents), headings],
    )
    ship, honeypot = advance_ship(params, state.ship, state.honeypot)
    return WorldState(
        tick=state.tick + 1,
        ship=ship,
        honeypot=honeypot,
        ft=moved.ft,
        ft_heading=headings.copy(),
        attacker=moved.attacker,
        gamma=moved.gamma,
        los=moved.los,
    )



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


def assert_close(a: np.ndarray, b: np.ndarray, where: object) -> None:
    """Equal in shape and type; equal values for integers, within 1e-12 relative (and a
    nanometre) for floats: the tolerance of two orders of summation, not of a model."""
    assert a.dtype == b.dtype and a.shape == b.shape, where
    if a.dtype.kind == "f":
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-9, err_msg=str(where))
    else:
        assert np.array_equal(a, b), where
