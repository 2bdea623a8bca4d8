"""Finite normal-form games: the built-in ones, Gambit's ``.nfg`` files, and equilibrium gaps.

A game of ``N`` players holds ``payoffs`` of shape ``(N, A_1, …, A_N)``:
``payoffs[i][a]`` is player i's payoff ``uᵢ(a)`` for the pure profile ``a``.

The gap of a joint distribution ``z`` over profiles (Hart & Mas-Colell 2000):

* coarse correlated (what unconditional regret matching drives to zero, Theorem 1):
  ``ε(z) = maxᵢ max_θ Σ_a z(a)·[uᵢ(θ, a₋ᵢ) − uᵢ(a)]``;
* correlated (conditional regret matching): ``maxᵢ Σ_k max_θ Σ_{a: aᵢ=k} z(a)·[uᵢ(θ, a₋ᵢ) −
  uᵢ(a)]``, the largest gain of a player who may switch each of its actions separately.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from comms.errors import DecoynetError

F64 = NDArray[np.float64]


class GameError(DecoynetError, ValueError):
    """A game that cannot be built or read; the message names the file and line."""


@dataclass(frozen=True)
class Game:
    """A finite game in strategic form."""

    name: str
    payoffs: F64

    @property
    def n_players(self) -> int:
        """Number of players ``N``."""
        return int(self.payoffs.shape[0])

    @property
    def n_actions(self) -> tuple[int, ...]:
        """Each player's number of actions."""
        return tuple(int(a) for a in self.payoffs.shape[1:])

    @property
    def payoff_range(self) -> float:
        """Largest minus smallest payoff over every player and profile."""
        return float(self.payoffs.max() - self.payoffs.min())

    def against(self, i: int, others: Sequence[F64]) -> F64:
        """Player i's expected payoff of each of its actions against ``others``, a product
        of each other player's distribution over its actions (a pure action: one-hot)."""
        u = np.moveaxis(self.payoffs[i], i, 0)  # own action first, then the others in order
        for dist in others:
            u = np.tensordot(u, dist, axes=([1], [0]))
        result: F64 = u
        return result


def _two_player(name: str, row: list[list[float]], col: list[list[float]]) -> Game:
    return Game(name, np.array([row, col], dtype=np.float64))


def random_game(players: int, actions: int, seed: int) -> Game:
    """Payoffs uniform in [0, 1) for ``players`` players of ``actions`` actions each."""
    rng = np.random.default_rng(seed)
    shape = (players, *([actions] * players))
    return Game(f"random-{players}x{actions}-seed{seed}", rng.uniform(0.0, 1.0, size=shape))


RPS = [[0.0, -1.0, 1.0], [1.0, 0.0, -1.0], [-1.0, 1.0, 0.0]]
PENNIES = [[1.0, -1.0], [-1.0, 1.0]]

#: The built-in games by name (``random`` takes its size and seed from the config).
BUILTIN: dict[str, Game] = {
    "rock-paper-scissors": _two_player("rock-paper-scissors", RPS,
                                       [[-x for x in r] for r in RPS]),
    # Shapley (1964): fictitious play cycles; regret matching still reaches a CCE.
    "shapley": _two_player("shapley", [[0, 1, 0], [0, 0, 1], [1, 0, 0]],
                           [[0, 0, 1], [1, 0, 0], [0, 1, 0]]),
    "coordination": _two_player("coordination", [[2, 0], [0, 1]], [[2, 0], [0, 1]]),
    "matching-pennies": _two_player("matching-pennies", PENNIES,
                                    [[-x for x in r] for r in PENNIES]),
}
GAME_NAMES: tuple[str, ...] = (*BUILTIN, "random")


def joint_distribution(game: Game, plays: NDArray[np.int64]) -> F64:
    """The empirical distribution of the pure profiles ``plays`` ``(T, N)``."""
    counts = np.zeros(game.n_actions)
    np.add.at(counts, tuple(plays.T), 1.0)
    result: F64 = counts / max(len(plays), 1)
    return result


def _deviations(game: Game, i: int, z: F64) -> F64:
    """``D[k, θ] = Σ_{a: aᵢ=k} z(a)·[uᵢ(θ, a₋ᵢ) − uᵢ(a)]`` for player i ``(Aᵢ, Aᵢ)``."""
    u = np.moveaxis(game.payoffs[i], i, 0)  # (Aᵢ own, others…)
    zi = np.moveaxis(z, i, 0)  # (Aᵢ played, others…)
    others = tuple(range(1, u.ndim))
    gain = np.tensordot(zi, u, axes=(others, others))  # [k, θ] = Σ z(k, a₋ᵢ) uᵢ(θ, a₋ᵢ)
    played = (zi * u).sum(axis=others)  # Σ z(k, a₋ᵢ) uᵢ(k, a₋ᵢ)
    result: F64 = gain - played[:, None]
    return result


def cce_gap(game: Game, z: F64) -> float:
    """The coarse-correlated-equilibrium gap ``ε(z)`` (never below 0)."""
    return max(0.0, max(float(_deviations(game, i, z).sum(axis=0).max())
                        for i in range(game.n_players)))


def ce_gap(game: Game, z: F64) -> float:
    """The correlated-equilibrium gap: each action of each player switched on its own."""
    return max(0.0, max(float(np.maximum(_deviations(game, i, z), 0.0).max(axis=1).sum())
                        for i in range(game.n_players)))


_TOKEN = re.compile(r'"(?:[^"\\]|\\.)*"|[{}]|[^\s{}"]+')


def _tokens(text: str) -> list[tuple[str, int]]:
    """The file's tokens, each with its line number."""
    out = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        out += [(m.group(0), lineno) for m in _TOKEN.finditer(line)]
    return out


class _Reader:
    """Tokens of an ``.nfg`` file, read in order, with errors that name the line."""

    def __init__(self, path: str, text: str) -> None:
        self.path, self.toks, self.k = path, _tokens(text), 0

    def fail(self, what: str) -> GameError:
        line = self.toks[min(self.k, len(self.toks) - 1)][1] if self.toks else 1
        return GameError(f"{self.path}:{line}: {what}")

    def next(self, literal: str | None = None, what: str = "more") -> str:
        """The next token (which must be ``literal`` when given)."""
        if self.k >= len(self.toks):
            raise self.fail(f"the file ends early (expected {literal or what})")
        tok = self.toks[self.k][0]
        if literal is not None and tok != literal:
            raise self.fail(f"expected {literal!r}, got {tok!r}")
        self.k += 1
        return tok

    def peek(self) -> str | None:
        return self.toks[self.k][0] if self.k < len(self.toks) else None

    def quoted(self) -> str:
        tok = self.next(what="a quoted name")
        if not tok.startswith('"'):
            self.k -= 1
            raise self.fail(f"expected a quoted name, got {tok!r}")
        return tok[1:-1]

    def number(self) -> float:
        tok = self.next(what="a number")
        try:
            return float(Fraction(tok.rstrip(",")))
        except (ValueError, ZeroDivisionError):
            self.k -= 1
            raise self.fail(f"expected a number, got {tok!r}") from None

    def block(self, item: str) -> list[str]:
        """``{ x y … }``: the raw tokens inside, for one level."""
        self.next("{")
        out = []
        while self.peek() != "}":
            if self.peek() is None:
                raise self.fail(f"unclosed {{ of {item}")
            out.append(self.next())
        self.next("}")
        return out


def read_nfg(path: Path) -> Game:
    """A game from Gambit's strategic-form file (``NFG 1 R``, payoff or outcome version)."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise GameError(f"cannot read game file {path}: {exc}") from exc
    r = _Reader(str(path), text)
    r.next("NFG")
    r.next("1")
    if r.next(what="R") not in ("R", "D"):
        r.k -= 1
        raise r.fail("expected the header NFG 1 R")
    title = r.quoted()
    players = [p.strip('"') for p in r.block("the players")]
    actions = _strategies(r, len(players))
    if (r.peek() or "").startswith('"'):
        r.quoted()  # the comment
    profiles = int(np.prod(actions))
    if r.peek() == "{":
        flat = _outcome_payoffs(r, len(players), profiles)
    else:
        flat = np.array([r.number() for _ in range(profiles * len(players))])
    if r.peek() is not None:
        raise r.fail(f"unexpected {r.peek()!r} after the last payoff")
    # Gambit lists the profiles with the first player's strategy changing fastest.
    table = flat.reshape(*reversed(actions), len(players))
    payoffs = np.moveaxis(table.transpose(*reversed(range(len(players))), len(players)), -1, 0)
    return Game(title or path.stem, np.ascontiguousarray(payoffs, dtype=np.float64))


def _strategies(r: _Reader, n_players: int) -> list[int]:
    """``{ 3 2 }`` or ``{ { "a" "b" "c" } { "x" "y" } }``: each player's action count."""
    r.next("{")
    counts: list[int] = []
    while r.peek() != "}":
        if r.peek() == "{":
            names = r.block(f"player {len(counts) + 1}'s strategies")
            counts.append(len(names))
        else:
            tok = r.next(what="a number of strategies")
            if not tok.isdigit() or int(tok) < 1:
                r.k -= 1
                raise r.fail(f"expected a number of strategies, got {tok!r}")
            counts.append(int(tok))
    if len(counts) != n_players:
        raise r.fail(f"{n_players} players but {len(counts)} strategy counts")
    r.next("}")
    return counts


def _outcome_payoffs(r: _Reader, n_players: int, profiles: int) -> F64:
    """The outcome version: ``{ { "name" u1, u2, … } … }``, then an outcome index per
    profile (0: the null outcome, every payoff 0)."""
    outcomes = [np.zeros(n_players)]
    r.next("{")
    while r.peek() == "{":
        r.next("{")
        r.quoted()
        outcomes.append(np.array([r.number() for _ in range(n_players)]))
        r.next("}")
    r.next("}")
    flat = []
    for _ in range(profiles):
        index = int(r.number())
        if not 0 <= index < len(outcomes):
            r.k -= 1
            raise r.fail(f"outcome {index} is not one of 0…{len(outcomes) - 1}")
        flat.append(outcomes[index])
    return np.concatenate(flat) if flat else np.zeros(0)


def write_nfg(game: Game, path: Path) -> None:
    """Write ``game`` as a payoff-version ``.nfg`` file, as Gambit and OpenSpiel read."""
    n = game.n_players
    flat = np.moveaxis(game.payoffs, 0, -1).transpose(*reversed(range(n)), n).ravel()
    head = (f'NFG 1 R "{game.name}" {{ ' + " ".join(f'"Player {i + 1}"' for i in range(n)) +
            " } { " + " ".join(str(a) for a in game.n_actions) + " }\n\n")
    path.write_text(head + " ".join(repr(float(x)) for x in flat) + "\n", encoding="utf-8")
