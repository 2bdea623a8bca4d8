"""Regret matching with a discount factor, for any finite game.

The pure functions operate on arrays whose last axis is the action; any leading axes
(seeds, agents) are batch axes. They never mutate their inputs. :class:`RegretMatcher`
wraps them into a small stateful learner for one player of a finite game.

References: Hart & Mas-Colell (2000), "A simple adaptive procedure leading to correlated
equilibrium" (unconditional regret matching, Theorem B); the paper's eq. (3)–(4) and
Algorithm 1; Tammelin (2014) for regret matching+.
"""

from __future__ import annotations

from typing import Annotated

import numpy as np
from numpy.typing import NDArray
from pydantic import AfterValidator

F64 = NDArray[np.float64]
Mask = NDArray[np.bool_]


def check_rho(rho: float | None) -> float | None:
    """``rho`` if it is a discount of eq. (4), in ``(0, 1]``, or None (``ρ_t = 1/t``)."""
    if rho is not None and not 0.0 < rho <= 1.0:
        raise ValueError(f"rho must be in (0, 1] or None (ρ_t = 1/t), got {rho}")
    return rho


#: The regret discount ρ of eq. (4) as a config field; None: ``ρ_t = 1/t`` (eq. (3)).
Rho = Annotated[float | None, AfterValidator(check_rho)]


def pick(values: F64, index: NDArray[np.int64]) -> F64:
    """``values[..., index[...]]``: one entry of the last axis per leading index."""
    k = values.shape[-1]
    flat = np.ascontiguousarray(values).reshape(-1, k)
    picked: F64 = flat[np.arange(flat.shape[0]), index.reshape(-1)].reshape(index.shape)
    return picked


def instant_regret(payoffs: F64, played: NDArray[np.int64]) -> F64:
    """Immediate regret ``R(θ) = U(θ, a₋ᵢ) − U(a)`` (paper, after eq. (3)).

    Args:
        payoffs: ``U(θ, a₋ᵢ)`` for every action θ, shape ``(..., K)``.
        played: index of the action played, shape ``(...)``.
    """
    shape = payoffs.shape[:-1]
    played_payoff = pick(payoffs, played if played.shape == shape else np.broadcast_to(
        played, shape))
    return payoffs - played_payoff[..., None]


def discounted_update(average: F64, regret: F64, rho: F64 | float, where: Mask | None) -> F64:
    """Eq. (4): ``R̄ ← (1 − ρ)·R̄ + ρ·R`` on the actions in ``where``; others unchanged.

    With ``ρ = 1/t`` it is the running mean of eq. (3).
    """
    updated = (1.0 - rho) * average + rho * regret
    if where is None:
        return updated
    return np.where(where, updated, average)


def matching_weights(average: F64, mask: Mask | None) -> F64:
    """Unnormalised regret-matching policy ``[R̄(θ)]⁺`` over the feasible actions."""
    positive = np.maximum(average, 0.0)
    if mask is None:
        return positive
    return np.where(mask, positive, 0.0)


def normalise(weights: F64) -> F64:
    """Weights to probabilities along the last axis (all-zero rows stay zero)."""
    total = weights.sum(axis=-1, keepdims=True)
    result: F64 = np.divide(weights, total, out=np.zeros_like(weights), where=total > 0.0)
    return result


def sample(weights: F64, u: F64) -> NDArray[np.int64]:
    """Inverse-CDF sample of an index per row of non-negative ``weights``.

    Exact and shape-independent: a row's result depends only on that row and its uniform
    ``u`` in ``[0, 1)``, never on the batch it is computed in. Every row needs a positive
    weight.
    """
    cdf = np.cumsum(weights, axis=-1)
    threshold = np.asarray(u)[..., None] * cdf[..., -1:]
    idx = np.sum(cdf <= threshold, axis=-1)
    last_positive = weights.shape[-1] - 1 - np.argmax(weights[..., ::-1] > 0.0, axis=-1)
    result: NDArray[np.int64] = np.minimum(idx, last_positive).astype(np.int64)
    return result


class RegretMatcher:
    """One player's regret matcher for a finite game (Algorithm 1 / eq. (3)–(4)).

    Example:
        >>> rm = RegretMatcher(n_actions=3, rho=None, seed=0)
        >>> a = rm.act()
        >>> rm.update(np.array([0.0, 1.0, -1.0]), played=a)
        >>> rm.policy().sum()
        1.0

    Args:
        n_actions: number of actions ``K``.
        rho: ``None`` for ``ρ_t = 1/t`` (classic regret matching, eq. (3)); a float in
            ``(0, 1]`` for the constant discount of eq. (4).
        seed: seed of the player's own generator (ignored when ``rng`` is given).
        rng: a generator to draw actions from.
    """

    def __init__(
        self,
        n_actions: int,
        rho: float | None = None,
        seed: int | None = None,
        *,
        rng: np.random.Generator | None = None,
    ) -> None:
        if n_actions < 1:
            raise ValueError(f"n_actions must be >= 1, got {n_actions}")
        check_rho(rho)
        self.n_actions = n_actions
        self.rho = rho
        self._rng = rng if rng is not None else np.random.default_rng(seed)
        self._average = np.zeros(n_actions)
        self._t = 0

    @property
    def t(self) -> int:
        """Number of updates so far."""
        return self._t

    @property
    def average_regret(self) -> F64:
        """The average regret vector ``R̄`` (a copy)."""
        return self._average.copy()

    def restore(self, average: F64, t: int) -> None:
        """Resume from a saved :attr:`average_regret` after ``t`` updates (a checkpoint)."""
        avg = np.asarray(average, dtype=np.float64)
        if avg.shape != (self.n_actions,) or t < 0:
            raise ValueError(f"a saved regret vector of shape ({self.n_actions},) and t >= 0 "
                             f"is needed, got {avg.shape} and {t}")
        self._average, self._t = avg.copy(), int(t)

    def _mask(self, mask: Mask | None) -> Mask:
        if mask is None:
            return np.ones(self.n_actions, dtype=bool)
        m = np.asarray(mask, dtype=bool)
        if m.shape != (self.n_actions,) or not m.any():
            raise ValueError(f"mask must be {self.n_actions} booleans with one True, got {m}")
        return m

    def policy(self, mask: Mask | None = None, fallback: int | None = None) -> F64:
        """The current mixed strategy over the actions (Algorithm 1, step 7).

        Proportional to the positive average regrets on the feasible set; with none
        positive, a point mass on ``fallback`` if given (the decoy supplies argmin |D|),
        otherwise uniform over the feasible set.
        """
        m = self._mask(mask)
        w = matching_weights(self._average, m)
        if not (w > 0.0).any():
            if fallback is not None:
                if not m[fallback]:
                    raise ValueError(f"fallback action {fallback} is not in the mask")
                w = np.zeros(self.n_actions)
                w[fallback] = 1.0
            else:
                w = m.astype(np.float64)
        return normalise(w)

    def act(self, mask: Mask | None = None, fallback: int | None = None) -> int:
        """Sample an action from :meth:`policy`."""
        return int(sample(self.policy(mask, fallback), np.array(self._rng.random())))

    def _step_size(self) -> float:
        return 1.0 / self._t if self.rho is None else self.rho

    def update(self, payoffs: F64, played: int, mask: Mask | None = None) -> None:
        """Record one round: ``payoffs[k] = u(k, a₋ᵢ)`` for every action k.

        Actions outside ``mask`` (the regret domain) carry no regret.
        """
        u = np.asarray(payoffs, dtype=np.float64)
        if u.shape != (self.n_actions,):
            raise ValueError(f"payoffs must have shape ({self.n_actions},), got {u.shape}")
        if not 0 <= played < self.n_actions:
            raise ValueError(f"played must be in [0, {self.n_actions}), got {played}")
        self._t += 1
        regret = u - u[played]
        avg = discounted_update(self._average, regret, self._step_size(), None)
        if mask is not None:
            avg = np.where(self._mask(mask), avg, 0.0)
        self._average = self._clip(avg)

    def _clip(self, average: F64) -> F64:
        return average


class RegretMatcherPlus(RegretMatcher):
    """Regret matching+ (Tammelin 2014): regrets are clipped at zero after each update.

    With ``ρ_t = 1/t`` this is ``Q ← max(0, Q + R)`` scaled by ``1/t``.
    """

    def _clip(self, average: F64) -> F64:
        return np.maximum(average, 0.0)


class ConditionalRegretMatcher:
    """Conditional regret matching (Hart & Mas-Colell 2000, "A simple adaptive procedure
    leading to correlated equilibrium"): the empirical distribution of joint play converges
    to the set of *correlated* equilibria, where unconditional regret matching reaches only
    the coarse correlated ones.

    The player keeps, for each pair of its actions (j, k), the average regret of having
    played k each time it played j, ``D(j, k) = (1/t) Σ_{τ ≤ t: aᵢ = j} [uᵢ(k, a₋ᵢ) − uᵢ(a)]``.
    After playing j it switches to k ≠ j with probability ``[D(j, k)]⁺ / μ`` and stays with
    the rest; ``μ > 2·max|uᵢ|·(K − 1)`` keeps that a probability (their condition).

    Args:
        n_actions: number of actions ``K``.
        mu: the inertia μ (> 0).
        rng: a generator to draw actions from.
    """

    def __init__(self, n_actions: int, mu: float, *, rng: np.random.Generator) -> None:
        if n_actions < 1 or not mu > 0.0:
            raise ValueError(f"need n_actions >= 1 and mu > 0, got {n_actions} and {mu}")
        self.n_actions = n_actions
        self.mu = mu
        self._rng = rng
        self._regret = np.zeros((n_actions, n_actions))
        self._t = 0
        self._last = -1

    @property
    def t(self) -> int:
        """Number of updates so far."""
        return self._t

    @property
    def average_regret(self) -> F64:
        """The conditional average regrets ``D`` ``(K, K)`` (a copy)."""
        return self._regret.copy()

    def restore(self, average: F64, t: int) -> None:
        """Resume from a saved :attr:`average_regret` after ``t`` updates (a checkpoint)."""
        regret = np.asarray(average, dtype=np.float64)
        if regret.shape != (self.n_actions, self.n_actions) or t < 0:
            raise ValueError(f"a saved ({self.n_actions}, {self.n_actions}) regret matrix and "
                             f"t >= 0 are needed, got {regret.shape} and {t}")
        self._regret, self._t = regret.copy(), int(t)

    def policy(self) -> F64:
        """The next play's distribution: uniform before the first round, else mostly the
        last action, switching to k with probability ``[D(last, k)]⁺ / μ``."""
        if self._last < 0:
            return np.full(self.n_actions, 1.0 / self.n_actions)
        p = np.maximum(self._regret[self._last], 0.0) / self.mu
        p[self._last] = 0.0
        p[self._last] = max(0.0, 1.0 - float(p.sum()))
        return normalise(p)

    def act(self) -> int:
        """Sample the next action from :meth:`policy`."""
        return int(sample(self.policy(), np.array(self._rng.random())))

    def update(self, payoffs: F64, played: int) -> None:
        """Record one round: ``payoffs[k] = u(k, a₋ᵢ)`` for every action k; ``played`` is
        what this player played."""
        u = np.asarray(payoffs, dtype=np.float64)
        if u.shape != (self.n_actions,) or not 0 <= played < self.n_actions:
            raise ValueError(f"payoffs of shape ({self.n_actions},) and a played action in "
                             f"[0, {self.n_actions}) are needed, got {u.shape} and {played}")
        self._t += 1
        self._regret *= (self._t - 1) / self._t
        self._regret[played] += (u - u[played]) / self._t
        self._last = played
