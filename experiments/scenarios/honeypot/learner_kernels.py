"""The decoy learner: Algorithm 1 on the Honeypot Ambush, compiled.

One tick for agent i (SCENARIO, "One step"): :func:`choose` samples ``aᵢ`` from the policy
over the action set ``Aᵢ`` (Algorithm 1 step 3); the world steps; :func:`learn` computes
``Uᵢ(θ, a₋ᵢ)`` for every heading θ (eq. (2): ``min_j d_j − w1·max_{j,k} r_jk − w2·ℓᵢ``
with agent i's FT and attacker re-propagated under θ, or the baseline's own miss distance
``dᵢ``), the instant regrets ``Rᵢ(θ) = Uᵢ(θ, a₋ᵢ) − Uᵢ(a)`` (eq. (3)), the discounted
update ``R̄ ← (1 − ρ)R̄ + ρR`` (eq. (4)), the next action set (the turn window and, while
the HVA is in the attacker's field of view, the one-step look-ahead range gate; Algorithm
1 step 6) and the next policy, regret matching over that set (step 7).

A decoy process learns for one episode and the agents it hosts, on arrays of ``K``
headings: NumPy's cost per call, not the arithmetic, is what its tick would pay, again on
caches that the other processes of a small machine have evicted. These kernels (numba,
compiled once per machine and cached on disk) take one row per agent of each episode,
``R = B·M`` rows of ``K`` headings, and loop over them in machine code. The arc tangents
are NumPy calls on the arrays the world's step uses too, so that the counterfactual of the
heading played is the state the world reached bit for bit. A loop over agents and headings
is the point here; everywhere else it is a bug.

Decoy processes, the PettingZoo env and the in-process runner run these; a NumPy statement
of the same algorithm is kept with the tests as the reference they are checked against.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any, NamedTuple, get_args

import numpy as np

from agents.regret import F64, Mask
from experiments.scenarios.honeypot import dynamics as dyn
from experiments.scenarios.honeypot import world_kernels
from experiments.scenarios.honeypot.decoy import I64, DecoyMemory, StepReport
from experiments.scenarios.honeypot.geometry import MissModel
from experiments.scenarios.honeypot.learner_params import LearnerParams
from experiments.scenarios.honeypot.world_kernels import jit, wrap
from experiments.scenarios.honeypot.world_params import WorldParams

_MISS_MODELS: tuple[str, ...] = get_args(MissModel)
_VELOCITY_LINE, _LOS_LINE = _MISS_MODELS.index("velocity_line"), _MISS_MODELS.index("los_line")
_RHO_CONSTANT, _RHO_GLOBAL, _RHO_PER_HEADING = 0, 1, 2  # how ρ is chosen
#: Up to this many FTs, a kernel pairs them all: sifting out those in no widest or
#: farthest pair costs more than it saves.
_FEW = 16


@jit
def _maximum(a: float, b: float) -> float:
    """``np.maximum`` of two floats (the first on a tie, NaN first)."""
    return a if a >= b or a != a else b


@jit
def _minimum(a: float, b: float) -> float:
    """``np.minimum`` of two floats."""
    return a if a <= b or a != a else b


@jit
def _line_miss(tx: float, ty: float, ox: float, oy: float, dx: float, dy: float) -> float:
    """:func:`experiments.scenarios.honeypot.geometry.line_miss` of one path."""
    rx, ry = tx - ox, ty - oy
    if rx * dx + ry * dy > 0.0:
        return abs(rx * dy - ry * dx)
    return math.hypot(rx, ry)


@jit
def _miss(model: int, sx: float, sy: float, svx: float, svy: float, ax: float, ay: float,
          gamma: float, speed: float, fx: float, fy: float) -> float:
    """:func:`experiments.scenarios.honeypot.geometry.miss_distance` of one attacker."""
    if model == _VELOCITY_LINE:
        return _line_miss(sx, sy, ax, ay, math.cos(gamma), math.sin(gamma))
    if model == _LOS_LINE:
        lx, ly = fx - ax, fy - ay
        length = math.hypot(lx, ly)
        return _line_miss(sx, sy, ax, ay, lx / length, ly / length)
    rx, ry = sx - ax, sy - ay
    wx, wy = svx - speed * math.cos(gamma), svy - speed * math.sin(gamma)
    ww = wx * wx + wy * wy
    tau = -(rx * wx + ry * wy) / ww if ww > 0.0 else 0.0
    tau = _maximum(tau, 0.0)
    return math.hypot(rx + tau * wx, ry + tau * wy)


@jit
def _payoffs(model: int, coop: bool, w1: float, w2: float, speed: float, ship_speed: float,
             ship: Any, hp: Any, ft: Any, att: Any, gamma: Any, row_b: Any, row_i: Any,
             lft: Any, latt: Any, lgamma: Any) -> Any:
    """The counterfactual rewards of eq. (2) (``coop``) or the own miss distances
    ``(R, K)``: the state of ``B`` episodes after the joint action, the look-ahead of ``R``
    agents under every heading (row r: agent ``row_i[r]`` of episode ``row_b[r]``)."""
    rows, k_count = lgamma.shape
    b_count, n = gamma.shape
    u = np.empty((rows, k_count))
    d_all = np.empty((b_count, n))
    widest = np.empty(b_count)  # each episode's widest FT separation, and its two FTs
    ends = np.empty((b_count, 2), dtype=np.int64)
    for b in range(b_count):
        for j in range(n):
            d_all[b, j] = _miss(model, ship[b, 0], ship[b, 1], 0.0, ship_speed, att[b, j, 0],
                                att[b, j, 1], gamma[b, j], speed, ft[b, j, 0], ft[b, j, 1])
        widest[b], ends[b, 0], ends[b, 1] = _widest(ft, b, n, -1)
    far, far_sq = np.empty(n, dtype=np.int64), np.empty(n)
    for row in range(rows):
        b, i = row_b[row], row_i[row]
        others_min = np.inf
        for j in range(n):
            if j != i:
                others_min = min(others_min, d_all[b, j])
        # The others' widest separation is the team's, unless agent i is one of its ends.
        others_sep = widest[b] if i != ends[b, 0] and i != ends[b, 1] else _widest(ft, b, n, i)[0]
        n_far = _farthest_candidates(ft, b, n, i, lft, row, far, far_sq) if coop else 0
        for k in range(k_count):
            ox, oy = lft[row, k, 0], lft[row, k, 1]
            own = _miss(model, ship[b, 0], ship[b, 1], 0.0, ship_speed, latt[row, k, 0],
                        latt[row, k, 1], lgamma[row, k], speed, ox, oy)
            if not coop:
                u[row, k] = own
                continue
            sq = 0.0
            for e in range(n_far):
                j = far[e]
                dx, dy = ox - ft[b, j, 0], oy - ft[b, j, 1]
                sq = max(sq, dx * dx + dy * dy)
            sep = _maximum(math.sqrt(sq), others_sep)
            to_hp = math.hypot(ox - hp[b, 0], oy - hp[b, 1])
            u[row, k] = _minimum(own, others_min) - w1 * sep - w2 * to_hp
    return u


@jit
def _farthest_candidates(ft: Any, b: int, n: int, i: int, lft: Any, row: int, out: Any,
                         sq: Any) -> int:
    """The FTs of episode ``b`` but agent ``i``'s that can be the farthest from one of row
    ``row``'s look-ahead positions, written to ``out``; how many. The max of eq. (2)'s
    separations taken over them alone is the max over all the others, bit for bit.

    The positions lie within ``r`` of the first, ``c``: an FT nearer to ``c`` than the
    farthest one by more than ``2r`` (and a margin far above rounding) is nearer to every
    position than that one is, so it is never the max. A team held together keeps only the
    rim opposite: a look-ahead costs ``K`` times a few, not ``K`` times ``N`` (a team of
    :data:`_FEW` or fewer pairs every FT). ``sq``: room for ``N`` squared distances."""
    if n <= _FEW:
        count = 0
        for j in range(n):
            if j != i:
                out[count] = j
                count += 1
        return count
    k_count = lft.shape[1]
    cx, cy = lft[row, 0, 0], lft[row, 0, 1]
    r = 0.0
    for k in range(k_count):
        r = max(r, math.hypot(lft[row, k, 0] - cx, lft[row, k, 1] - cy))
    best = 0.0
    for j in range(n):
        dx, dy = cx - ft[b, j, 0], cy - ft[b, j, 1]
        sq[j] = dx * dx + dy * dy
        if j != i:
            best = max(best, sq[j])
    bound = max(0.0, math.sqrt(best) - 2.0 * r - 1e-7 * (math.sqrt(best) + r) - 1e-9)
    count = 0
    for j in range(n):
        if j != i and sq[j] >= bound * bound and not (
                count > 0 and _same_place(ft, b, j, out[count - 1])):
            out[count] = j  # of a run of FTs in one place (those not heard of), the first
            count += 1
    return count


@jit
def _widest(ft: Any, b: int, n: int, without: int) -> Any:
    """The widest separation of two FTs of episode ``b`` but agent ``without``'s, and the
    two agents (-1, -1 where none is above 0): the max of ``hypot(ft_j - ft_q)`` over pairs
    (exact in any order: ``hypot`` of a difference and of its negation are the same).

    Only FTs that can reach past a separation already found are paired: a pair of the
    bounding box's extreme FTs gives a lower bound, and an FT whose farthest corner of the
    box is nearer than it (by a margin far above rounding) is in no wider pair. Nor is an
    FT inside the team's convex hull by more than that margin (:func:`_inside`). What is
    left is the team's rim: a team pairs a few FTs, not all of them."""
    x0, x1, y0, y1 = np.inf, -np.inf, np.inf, -np.inf
    extreme = np.full(4, -1, dtype=np.int64)  # the FTs at x0, x1, y0, y1
    for j in range(n):
        if j == without:
            continue
        x, y = ft[b, j, 0], ft[b, j, 1]
        if x < x0:
            x0, extreme[0] = x, j
        if x > x1:
            x1, extreme[1] = x, j
        if y < y0:
            y0, extreme[2] = y, j
        if y > y1:
            y1, extreme[3] = y, j
    best, one, other = 0.0, -1, -1
    for e in range(4):
        for f in range(e + 1, 4):
            j, q = min(extreme[e], extreme[f]), max(extreme[e], extreme[f])
            if j >= 0 and j != q:
                d = math.hypot(ft[b, j, 0] - ft[b, q, 0], ft[b, j, 1] - ft[b, q, 1])
                if d > best:
                    best, one, other = d, j, q
    rim = np.empty(n, dtype=np.int64)
    count = 0
    for j in range(n):
        if j == without:
            continue
        x, y = ft[b, j, 0], ft[b, j, 1]
        if math.hypot(max(x - x0, x1 - x), max(y - y0, y1 - y)) >= best * (1.0 - 1e-9):
            rim[count] = j
            count += 1
    if count > _FEW:
        count = _off_the_hull(ft, b, rim, count, 1e-9 * best)
    for e in range(count):
        j = rim[e]
        for f in range(e + 1, count):
            q = rim[f]
            d = math.hypot(ft[b, j, 0] - ft[b, q, 0], ft[b, j, 1] - ft[b, q, 1])
            if d > best:
                best, one, other = d, j, q
    return best, one, other


@jit
def _cross(ft: Any, b: int, o: int, a: int, q: int) -> Any:
    """The cross product of ``a - o`` and ``q - o``, FTs of episode ``b``."""
    ax, ay = ft[b, a, 0] - ft[b, o, 0], ft[b, a, 1] - ft[b, o, 1]
    return ax * (ft[b, q, 1] - ft[b, o, 1]) - ay * (ft[b, q, 0] - ft[b, o, 0])


@jit
def _same_place(ft: Any, b: int, j: int, q: int) -> bool:
    """Whether the FTs of agents ``j`` and ``q`` of episode ``b`` are in one place."""
    return ft[b, j, 0] == ft[b, q, 0] and ft[b, j, 1] == ft[b, q, 1]  # type: ignore[no-any-return]


@jit
def _off_the_hull(ft: Any, b: int, rim: Any, count: int, margin: float) -> int:
    """Of the ``count`` agents ``rim`` of episode ``b``, keep in ``rim`` those whose FT is
    not inside their convex hull by more than ``margin`` (:func:`_inside`), one of each
    place (an FT where another is makes pairs as wide as that one's); how many."""
    order = _by_position(ft, b, rim[:count])
    hull = np.empty(2 * order.size + 1, dtype=np.int64)
    h = _hull(ft, b, order, hull)
    kept = 0
    for e in range(order.size):
        j = order[e]
        if not (e > 0 and _same_place(ft, b, j, order[e - 1])) and not _inside(
                ft, b, j, hull, h, margin):
            rim[kept] = j
            kept += 1
    return kept


@jit
def _by_position(ft: Any, b: int, agents: Any) -> Any:
    """``agents`` of episode ``b`` in the order of their FTs' x, then y; of a run of them
    with their FT in one place (those not heard of), only the first."""
    ids = np.empty(agents.size, dtype=np.int64)
    m = 0
    for j in agents:
        if not (m > 0 and _same_place(ft, b, j, ids[m - 1])):
            ids[m] = j
            m += 1
    ids = ids[:m]
    by_y = ids[np.argsort(ft[b, ids, 1], kind="mergesort")]
    return by_y[np.argsort(ft[b, by_y, 0], kind="mergesort")]


@jit
def _hull(ft: Any, b: int, order: Any, out: Any) -> int:
    """The convex hull of the FTs of episode ``b`` of the agents ``order`` (in the order of
    :func:`_by_position`), its vertices counter-clockwise in ``out`` (Andrew's monotone
    chain); how many (under 3: none)."""
    if order.size < 3:
        return 0
    h = 0
    for chain in range(2):
        floor = 2 if chain == 0 else h + 1
        for e in range(order.size):
            q = order[e] if chain == 0 else order[order.size - 1 - e]
            while h >= floor and _cross(ft, b, out[h - 2], out[h - 1], q) <= 0.0:
                h -= 1
            out[h] = q
            h += 1
    h -= 1  # the last vertex is the first
    return h if h >= 3 else 0


@jit
def _inside(ft: Any, b: int, j: int, hull: Any, h: int, margin: float) -> bool:
    """Whether FT ``j`` lies inside the hull (``h`` vertices) by more than ``margin``.

    Such an FT is in no widest pair: for any FT p, the point of the hull beyond it as
    seen from p is farther from p by at least ``margin``, and that point lies on an edge,
    one of whose ends is farther still. The vertices are FTs, so the hull found lies
    within the true one whatever the rounding of its turns."""
    if h < 3 or margin <= 0.0:
        return False
    for e in range(h):
        a, c = hull[e], hull[(e + 1) % h]
        ex, ey = ft[b, c, 0] - ft[b, a, 0], ft[b, c, 1] - ft[b, a, 1]
        if _cross(ft, b, a, c, j) < margin * math.hypot(ex, ey):
            return False
    return True


@jit
def _update(u: Any, played: Any, regret: Any, count: Any, aset: Any, track: Any,
            spread: Any, on_aset: bool, t: Any, rho_kind: int, rho: float, adaptive: bool,
            phi: float, decay_others: bool, plus: bool) -> Any:
    """Eq. (3)–(4): the instant regrets, the counts, ρ (a constant, 1/t, 1/count, or
    adaptive: the tracking signal of Trigg & Leach, 1967, never below the clock's) and the
    new average regrets ``(R, K)``; each row's reward, ``u`` at the heading played."""
    m_count, k_count = u.shape
    r = np.empty_like(u)
    count_new = np.empty_like(u)
    regret_new = np.empty_like(u)
    track_new, spread_new = track.copy(), spread.copy()
    reward = np.empty(m_count)
    rho_mk = np.empty(k_count)
    e_abs = np.empty(k_count)
    for m in range(m_count):
        base = reward[m] = u[m, played[m]]
        for k in range(k_count):
            r[m, k] = u[m, k] - base
            inside = aset[m, k] or not on_aset
            count_new[m, k] = count[m, k] + (1.0 if inside else 0.0)
            if rho_kind == _RHO_CONSTANT:
                rho_mk[k] = rho
            elif rho_kind == _RHO_GLOBAL:
                rho_mk[k] = 1.0 / t[m]
            else:
                rho_mk[k] = 1.0 / _maximum(count_new[m, k], 1.0)
        if adaptive:
            for k in range(k_count):
                inside = aset[m, k] or not on_aset
                e = r[m, k] - regret[m, k] if inside else 0.0
                track_new[m, k] = (1.0 - phi) * track[m, k] + phi * e
                spread_new[m, k] = (1.0 - phi) * spread[m, k] + phi * abs(e)
                e_abs[k] = abs(track_new[m, k])
            total, drift = 0.0, 0.0
            for k in range(k_count):
                total += spread_new[m, k]
                drift += e_abs[k]
            signal = drift / (total if total > 0.0 else 1.0)
            for k in range(k_count):
                rho_mk[k] = _maximum(rho_mk[k], signal)
        for k in range(k_count):
            inside = aset[m, k] or not on_aset
            if decay_others and k == played[m]:
                inside = False
            avg = regret[m, k]
            value = (1.0 - rho_mk[k]) * avg + rho_mk[k] * r[m, k] if inside else avg
            regret_new[m, k] = _maximum(value, 0.0) if plus else value
    return r, count_new, regret_new, track_new, spread_new, reward


@jit
def _ahead(ft: Any, att: Any, row_b: Any, row_i: Any, steps: Any) -> Any:
    """The rows' FTs moved by every heading and their lines of sight from the attackers
    (the FT model, before the line of sight's arc tangent) ``(R, K, 2)``."""
    rows, k_count = row_b.size, steps.shape[1]
    ft_new = np.empty((rows, k_count, 2))
    rel = np.empty((rows, k_count, 2))
    for row in range(rows):
        b, i = row_b[row], row_i[row]
        for k in range(k_count):
            for c in range(2):
                ft_new[row, k, c] = ft[b, i, c] + steps[i, k, c]
                rel[row, k, c] = ft_new[row, k, c] - att[b, i, c]
    return ft_new, rel


@jit
def _fov_terms(ship: Any, att: Any, gamma: Any, ft: Any, velocity: bool) -> Any:
    """The cross and dot products of :func:`geometry.in_fov` for every attacker
    ``(B, N)``."""
    b_count, n = gamma.shape
    cross, dot = np.empty((b_count, n)), np.empty((b_count, n))
    for b in range(b_count):
        for j in range(n):
            if velocity:
                bx, by = math.cos(gamma[b, j]), math.sin(gamma[b, j])
            else:
                bx, by = ft[b, j, 0] - att[b, j, 0], ft[b, j, 1] - att[b, j, 1]
            rx, ry = ship[b, 0] - att[b, j, 0], ship[b, 1] - att[b, j, 1]
            cross[b, j] = bx * ry - by * rx
            dot[b, j] = bx * rx + by * ry
    return cross, dot


@jit
def _policy(ship: Any, ship_step: float, att: Any, gamma: Any, los: Any, row_b: Any, row_i: Any,
            ft_new: Any, los_new: Any, off_axis: Any, half_angle: float, regret: Any,
            count: Any, instant: Any, has_instant: bool, nav: float, reach: float,
            windows: Any, heading: Any, one_sided: bool, gate_m: float, on_aset: bool,
            instant_test: bool) -> Any:
    """Algorithm 1 steps 6–7 after the arc tangents (``off_axis``, the HVA's
    angle off each attacker's boresight ``(B, N)``), ``(R, K)``: the attackers one step
    ahead, the range gate, the action set, the fallback, the weights and each row's largest
    average regret on its action set."""
    rows, k_count = los_new.shape
    att_new = np.empty((rows, k_count, 2))
    gamma_new = np.empty((rows, k_count))
    gate = np.empty((rows, k_count))
    aset = np.empty((rows, k_count), dtype=np.bool_)
    weights = np.empty((rows, k_count))
    regret_out, count_out = regret.copy(), count.copy()
    fell_back = np.empty(rows, dtype=np.bool_)
    max_regret = np.empty(rows)
    turn = np.empty(k_count, dtype=np.bool_)
    for row in range(rows):
        b, i = row_b[row], row_i[row]
        sx, sy = ship[b, 0] + 0.0, ship[b, 1] + ship_step
        fov = abs(off_axis[b, i]) <= half_angle
        some = False
        for k in range(k_count):
            g = gamma[b, i] + nav * wrap(los_new[row, k] - los[b, i])
            gamma_new[row, k] = g
            ax, ay = att[b, i, 0] + reach * math.cos(g), att[b, i, 1] + reach * math.sin(g)
            att_new[row, k, 0], att_new[row, k, 1] = ax, ay
            gate[row, k] = (math.hypot(ax - ft_new[row, k, 0], ay - ft_new[row, k, 1])
                            - math.hypot(ax - sx, ay - sy))
            diff = (k - heading[b, i]) % k_count
            turn[k] = min(diff, k_count - diff) <= windows[i]
            d = gate[row, k] if one_sided else abs(gate[row, k])
            aset[row, k] = turn[k] and (d <= gate_m or not fov)
            some |= aset[row, k]
        fallback, best = 0, np.inf
        for k in range(k_count):
            if (aset[row, k] if some else turn[k]) and abs(gate[row, k]) < best:
                fallback, best = k, abs(gate[row, k])
        positive, instant_max, max_regret[row] = False, 0.0, -np.inf
        for k in range(k_count):
            if not some:
                aset[row, k] = k == fallback
            if on_aset and not aset[row, k]:
                regret_out[row, k], count_out[row, k] = 0.0, 0.0
            if aset[row, k]:
                max_regret[row] = max(max_regret[row], regret_out[row, k])
            weights[row, k] = _maximum(regret_out[row, k], 0.0) if aset[row, k] else 0.0
            positive |= weights[row, k] > 0.0
            if has_instant:
                instant_max = max(instant_max, instant[row, k] if aset[row, k] else 0.0)
        if instant_test and has_instant:
            positive &= instant_max > 0.0
        if not positive:
            for k in range(k_count):
                weights[row, k] = 1.0 if k == fallback else 0.0
        fell_back[row] = not positive
    return (att_new, gamma_new, gate, aset, weights, regret_out, count_out, fell_back,
            max_regret)


@jit
def _learn_ahead(model: int, coop: bool, w1: float, w2: float, speed: float,
                 ship_speed: float, ship: Any, hp: Any, ft: Any, att: Any, gamma: Any,
                 row_b: Any, row_i: Any, lft: Any, latt: Any, lgamma: Any, played: Any,
                 regret: Any, count: Any, aset: Any, track: Any, spread: Any, on_aset: bool,
                 t: Any, rho_kind: int, rho: float, adaptive: bool, phi: float,
                 decay_others: bool, plus: bool, steps: Any, velocity: bool) -> Any:
    """A learning step up to its arc tangents, in one call: :func:`_payoffs`,
    :func:`_update`, then :func:`_ahead` and :func:`_fov_terms` on the state reached."""
    u = _payoffs(model, coop, w1, w2, speed, ship_speed, ship, hp, ft, att, gamma, row_b,
                 row_i, lft, latt, lgamma)
    learnt = _update(u, played, regret, count, aset, track, spread, on_aset, t, rho_kind,
                     rho, adaptive, phi, decay_others, plus)
    return (learnt + _ahead(ft, att, row_b, row_i, steps)
            + _fov_terms(ship, att, gamma, ft, velocity))


@jit
def _sample(weights: Any, u: Any) -> Any:
    """:func:`agents.regret.sample` of each row ``(R,)``."""
    m_count, k_count = weights.shape
    out = np.empty(m_count, dtype=np.int64)
    cdf = np.empty(k_count)
    for m in range(m_count):
        total = 0.0
        for k in range(k_count):
            total += weights[m, k]
            cdf[k] = total
        last_positive = k_count - 1
        for k in range(k_count - 1, -1, -1):
            if weights[m, k] > 0.0:
                last_positive = k
                break
        threshold = u[m] * cdf[k_count - 1]
        below = 0
        for k in range(k_count):
            below += cdf[k] <= threshold
        out[m] = min(below, last_positive)
    return out


@dataclass(frozen=True, slots=True)
class _Settings:
    """The scalars of one learner and world, as the kernels take them."""

    model: int
    coop: bool
    w1: float
    w2: float
    speed: float
    ship_speed: float
    on_aset: bool
    rho_kind: int
    rho: float
    adaptive: bool
    phi: float
    decay_others: bool
    plus: bool
    nav: float
    reach: float
    ship_step: float
    one_sided: bool
    gate_m: float
    instant_test: bool
    velocity_boresight: bool
    half_angle: float
    steps: F64
    windows: I64


_SETTINGS: dict[tuple[int, int], tuple[LearnerParams, WorldParams, _Settings]] = {}


def _settings(learner: LearnerParams, params: WorldParams) -> _Settings:
    """The kernels' settings for ``learner`` and ``params``, made once per pair of objects
    (found by identity: hashing two pydantic models on every call costs more than a
    kernel's call)."""
    hit = _SETTINGS.get((id(learner), id(params)))
    if hit is not None and hit[0] is learner and hit[1] is params:
        return hit[2]
    made = _make_settings(learner, params)
    if len(_SETTINGS) < 256:  # each entry keeps its objects alive: their ids stay theirs
        _SETTINGS[(id(learner), id(params))] = (learner, params, made)
    return made


def _make_settings(learner: LearnerParams, params: WorldParams) -> _Settings:
    if learner.rho is not None:
        rho_kind, rho = _RHO_CONSTANT, learner.rho
    else:
        rho_kind = _RHO_GLOBAL if learner.rho_clock == "global" else _RHO_PER_HEADING
        rho = 0.0
    return _Settings(
        model=_MISS_MODELS.index(learner.miss_model), coop=learner.reward == "cooperative",
        w1=learner.w1, w2=learner.w2, speed=params.attacker_speed_mps,
        ship_speed=params.ship_speed_mps, on_aset=learner.regret_domain == "action_set",
        rho_kind=rho_kind, rho=rho, adaptive=learner.rho_adaptive, phi=learner.rho_smoothing,
        decay_others=learner.decay == "others", plus=learner.variant == "rm_plus",
        nav=params.nav_constant, reach=params.dt_s * params.attacker_speed_mps,
        ship_step=params.dt_s * params.ship_speed_mps,
        one_sided=params.gate_sides == "one_sided", gate_m=params.gate_m,
        instant_test=learner.positive_test == "instant",
        velocity_boresight=params.boresight == "velocity",
        half_angle=math.radians(params.fov_half_angle_deg),
        steps=np.ascontiguousarray(dyn.ft_steps(params)),
        windows=np.ascontiguousarray(params.turn_windows, dtype=np.int64))


@dataclass(frozen=True, slots=True)
class _Rows:
    """Which agent of which episode each row of the kernels is: ``b`` and ``i`` ``(R,)``,
    episode-major."""

    b: I64
    i: I64

    @classmethod
    def grid(cls, batch: int, agents: I64) -> _Rows:
        """Agents ``agents`` of each of ``batch`` episodes: a memory's rows."""
        return _grid(batch, tuple(agents.tolist()))

    @classmethod
    def each(cls, memories: Sequence[DecoyMemory]) -> _Rows:
        """The agents of each memory of one episode, memory j being episode j."""
        return _each(tuple(tuple(m.agents.tolist()) for m in memories))


@functools.lru_cache(maxsize=256)
def _grid(batch: int, agents: tuple[int, ...]) -> _Rows:
    ids = np.array(agents, dtype=np.int64)
    return _Rows(np.repeat(np.arange(batch), ids.size), np.tile(ids, batch))


@functools.lru_cache(maxsize=256)
def _each(agents: tuple[tuple[int, ...], ...]) -> _Rows:
    return _Rows(np.repeat(np.arange(len(agents)), [len(a) for a in agents]),
                 np.array([i for a in agents for i in a], dtype=np.int64))


_STATE = ("ship", "honeypot", "ft", "ft_heading", "attacker", "gamma", "los")


def _contiguous(state: dyn.WorldState) -> dyn.WorldState:
    """``state`` with C-contiguous arrays, the layout the kernels are compiled for (another
    layout would compile them again, in the middle of a run)."""
    if all(getattr(state, f).flags.c_contiguous for f in _STATE):
        return state
    return dyn.WorldState(tick=state.tick, **{
        f: np.ascontiguousarray(getattr(state, f)) for f in _STATE})


def _flat(a: np.ndarray) -> np.ndarray:
    """``(B, M, ...)`` as rows ``(B·M, ...)``, C-contiguous (see :func:`_contiguous`); one
    episode's by indexing, cheaper than a reshape."""
    one = a.shape[0] == 1 and a.ndim > 1
    return np.ascontiguousarray(a[0] if one else a.reshape(-1, *a.shape[2:]))


def _stacked(arrays: Sequence[np.ndarray]) -> np.ndarray:
    """Rows ``(R, ...)`` of several memories' ``(1, M, ...)`` arrays."""
    return np.concatenate([_flat(a) for a in arrays]) if len(arrays) > 1 else _flat(arrays[0])


class _Step(NamedTuple):
    """What a learning step gives for each of its rows ``(R, ...)``: the look-ahead, the
    range gate, the action set, the policy's weights, the regrets and their counts, the
    adaptive ρ's signals (:func:`_learn_rows`; zeros where :func:`_policy_rows` alone made
    it), then the report's ``reward``, ``max_avg_regret`` and ``fallback``."""

    ft: F64
    attacker: F64
    gamma: F64
    los: F64
    gate: F64
    action_set: Mask
    weights: F64
    regret: F64
    counts: F64  # (``count`` is a tuple's method)
    track: F64
    spread: F64
    reward: F64
    max_avg_regret: F64
    fallback: Mask


def _policy_rows(s: _Settings, state: dyn.WorldState, rows: _Rows, regret: F64, count: F64,
                 instant: F64 | None, ahead: tuple[np.ndarray, ...] | None = None,
                 learnt: tuple[F64, F64, F64] | None = None) -> _Step:
    """The next policy of each row (Algorithm 1 steps 6–7; ``state`` C-contiguous).
    ``ahead`` is what :func:`_ahead` and :func:`_fov_terms` give, when a kernel has
    computed it; ``learnt`` the ``track``, ``spread`` and ``reward`` of the learning step
    before, if any."""
    ft_new, rel, cross, dot = ahead or (
        *_ahead(state.ft, state.attacker, rows.b, rows.i, s.steps),
        *_fov_terms(state.ship, state.attacker, state.gamma, state.ft, s.velocity_boresight))
    los_new = np.arctan2(rel[..., 1], rel[..., 0])
    att, gamma, gate, aset, weights, regret, count, fallback, max_regret = _policy(
        state.ship, s.ship_step, state.attacker, state.gamma, state.los, rows.b, rows.i,
        ft_new, los_new, np.arctan2(cross, dot), s.half_angle, regret, count,
        instant if instant is not None else regret, instant is not None, s.nav, s.reach,
        s.windows, state.ft_heading, s.one_sided, s.gate_m, s.on_aset, s.instant_test)
    if learnt is None:
        zeros = np.zeros(regret.shape)
        learnt = zeros, zeros, np.zeros(rows.b.size)
    return _Step(ft_new, att, gamma, los_new, gate, aset, weights, regret, count, *learnt,
                 max_regret, fallback)


def _learn_rows(s: _Settings, state: dyn.WorldState, rows: _Rows, played: I64, t: I64,
                *memory: np.ndarray) -> _Step:
    """A learning step (steps 4–7) of each row: ``memory`` holds the rows ``(R, K, ...)`` of
    :data:`_READ`; ``t`` each row's update count."""
    ft, attacker, gamma, regret, count, aset, track, spread = memory
    r, count, regret, track, spread, reward, *ahead = _learn_ahead(
        s.model, s.coop, s.w1, s.w2, s.speed, s.ship_speed, state.ship, state.honeypot,
        state.ft, state.attacker, state.gamma, rows.b, rows.i, ft, attacker, gamma, played,
        regret, count, aset, track, spread, s.on_aset, t, s.rho_kind, s.rho, s.adaptive,
        s.phi, s.decay_others, s.plus, s.steps, s.velocity_boresight)
    return _policy_rows(s, state, rows, regret, count, r, tuple(ahead), (track, spread, reward))


#: What a learning step reads of a memory, in :func:`_learn_rows`'s order.
_READ = ("ft", "attacker", "gamma", "regret", "counts", "action_set", "track", "spread")


def _read(memory: DecoyMemory) -> list[np.ndarray]:
    """The arrays of ``memory`` a learning step reads, in :data:`_READ`'s order."""
    look = memory.lookahead
    return [look.ft, look.attacker, look.gamma, memory.regret, memory.count,
            memory.action_set, memory.track, memory.spread]


def _learned(step: _Step, agents: I64, t: int, shape: tuple[int, int],
             mine: slice | None = None) -> tuple[DecoyMemory, StepReport]:
    """The memory and report of ``step``'s rows as ``(B, M, ...)``, ``shape`` being
    ``(B, M)``; or of its rows ``mine`` of one episode, as ``(1, M, ...)``."""
    parts: list[Any]
    if mine is not None:
        parts = [a[None, mine] for a in step]
    elif shape[0] == 1:  # one episode: a new leading axis, cheaper than a reshape
        parts = [a[None] for a in step]
    else:
        parts = [a.reshape(shape + a.shape[1:]) for a in step]
    (ft, attacker, gamma, los, gate, aset, weights, regret, count, track, spread, reward,
     max_regret, fallback) = parts
    memory = DecoyMemory(
        agents=agents, regret=regret, count=count, t=t, action_set=aset, weights=weights,
        gate=gate, lookahead=dyn.Propagation(ft=ft, attacker=attacker, gamma=gamma, los=los),
        track=track, spread=spread)
    return memory, StepReport(reward, max_regret, fallback)


def resume(learner: LearnerParams, params: WorldParams, state: dyn.WorldState, agents: I64,
           regret: F64, count: F64, t: int) -> DecoyMemory:
    """The memory of learners that rejoin at ``state`` with regrets saved earlier."""
    agents = np.asarray(agents, dtype=np.int64)
    step = _policy_rows(_settings(learner, params), _contiguous(state),
                        _Rows.grid(state.batch, agents),
                        _flat(np.array(regret, dtype=float)),  # a copy: a checkpoint's
                        _flat(np.array(count, dtype=float)), None)  # arrays may be read-only
    return _learned(step, agents, t, (state.batch, agents.size))[0]


def start(learner: LearnerParams, params: WorldParams, state: dyn.WorldState, agents: I64,
          initial_noise: F64 | None = None) -> DecoyMemory:
    """The learners' memory at t = 0: empty regrets, the initial policy over ``A₁``
    (uniform, or the Dirichlet ``initial_noise`` ``(B, M, K)`` there)."""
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


def learn(learner: LearnerParams, params: WorldParams, memory: DecoyMemory, played: I64,
          state_next: dyn.WorldState) -> tuple[DecoyMemory, StepReport]:
    """Algorithm 1 steps 4–7 after the world stepped with the joint action: ``played``
    ``(B, M)``, ``state_next`` the team as the agents know it."""
    shape = memory.regret.shape[:2]
    rows = _Rows.grid(state_next.batch, memory.agents)
    step = _learn_rows(_settings(learner, params), _contiguous(state_next), rows,
                       _flat(np.asarray(played, dtype=np.int64)),
                       np.full(rows.b.size, memory.t + 1), *map(_flat, _read(memory)))
    return _learned(step, memory.agents, memory.t + 1, shape)


def realised_rewards(learner: LearnerParams, params: WorldParams, before: dyn.WorldState,
                     after: dyn.WorldState) -> F64:
    """Each decoy's reward at the heading it played ``(B, N)``: eq. (2) (or the baseline's
    own miss distance) at the state the joint action produced, as a learning step on the
    look-ahead of ``before`` computes it (its report's ``reward``)."""
    agents = np.arange(after.n_agents, dtype=np.int64)
    memory = start(learner, params, before, agents)
    return learn(learner, params, memory, after.ft_heading, after)[1].reward


def learn_each(learner: LearnerParams, params: WorldParams, memories: Sequence[DecoyMemory],
               played: I64, states: dyn.WorldState) -> list[tuple[DecoyMemory, StepReport]]:
    """:func:`learn` for several memories of one episode each, memory j on episode j of
    ``states`` (the decoys of one process, each on the team as it knows it), in one call
    of each kernel; ``played`` ``(R,)`` is what each agent of each memory played, in their
    order. The memories it returns stay rows of one block: learning on them next reads the
    block as it is."""
    if len(memories) == 1:
        return [learn(learner, params, memories[0], played[None, :], states)]
    rows = _Rows.each(memories)
    t = np.array([m.t + 1 for m in memories])[rows.b]
    step = _learn_rows(_settings(learner, params), _contiguous(states), rows,
                       np.asarray(played, dtype=np.int64), t, *_block_rows(memories))
    results, first = [], 0
    for m in memories:
        mine = slice(first, first + m.agents.size)
        first = mine.stop
        results.append(_learned(step, m.agents, m.t + 1, (1, rows.b.size), mine))
    _keep_block(tuple(memory for memory, _ in results), step)
    return results


@dataclass(frozen=True, slots=True)
class _Block:
    """The rows a :func:`learn_each` call made, with the memories it cut them into."""

    memories: tuple[DecoyMemory, ...]
    step: _Step


_BLOCKS: dict[int, _Block] = {}  # by the id of the first memory (kept alive here)


def _keep_block(memories: tuple[DecoyMemory, ...], step: _Step) -> None:
    if len(_BLOCKS) >= 64:  # blocks nobody learned on again (a decoy that started anew)
        _BLOCKS.clear()
    _BLOCKS[id(memories[0])] = _Block(memories, step)


def _block(memories: Sequence[DecoyMemory]) -> _Block | None:
    """The block ``memories`` are the rows of, in order, if they are."""
    block = _BLOCKS.get(id(memories[0]))
    if block is None or len(block.memories) != len(memories) or not all(
            a is b for a, b in zip(block.memories, memories, strict=True)):
        return None
    return block


def _block_rows(memories: Sequence[DecoyMemory]) -> tuple[np.ndarray, ...]:
    """The rows of ``memories`` for a learning step: their block's, or stacked anew."""
    block = _block(memories)
    if block is not None:
        del _BLOCKS[id(memories[0])]
        return tuple(getattr(block.step, f) for f in _READ)
    return tuple(_stacked(arrays) for arrays in zip(*map(_read, memories), strict=True))


def choose_each(memories: Sequence[DecoyMemory], u: F64) -> I64:
    """:func:`choose` for memories of one episode each, ``u`` ``(R,)`` the uniforms of
    their agents in their order: the headings ``(R,)``, in that order (from their block's
    rows when they are the rows of one)."""
    block = _block(memories) if len(memories) > 1 else None
    weights = _stacked([m.weights for m in memories]) if block is None else block.step.weights
    headings: I64 = _sample(weights, u)
    return headings


def choose(memory: DecoyMemory, u: F64) -> I64:
    """Each agent's heading sampled from its policy (Algorithm 1 step 3), ``u`` in [0, 1)
    ``(B, M)``."""
    rows = _sample(_flat(memory.weights), _flat(np.asarray(u, dtype=float)))
    result: I64 = rows.reshape(memory.weights.shape[:2])
    return result


@functools.cache
def warm_up(learner: LearnerParams, params: WorldParams) -> None:
    """Load (or compile) every kernel for this learner and world now, once per process: the
    first call of a kernel costs about half a second, which a tick should not pay."""
    state = dyn.initial(params, batch=1)
    memory = start(learner, params, state, np.zeros(1, dtype=np.int64))
    played = choose(memory, np.zeros((1, 1)))
    headings = np.zeros((1, params.n_agents), dtype=np.int64)
    learn(learner, params, memory, played, world_kernels.advance(params, state, headings))


if __name__ == "__main__":  # `python -m learner_kernels`: compile and cache the kernels now
    warm_up(LearnerParams(), WorldParams())
