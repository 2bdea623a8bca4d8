"""Normal-form games: the built-in ones, Gambit's .nfg files, and the equilibrium gaps."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from experiments.scenarios.matrix.games import (
    BUILTIN,
    Game,
    GameError,
    cce_gap,
    ce_gap,
    joint_distribution,
    random_game,
    read_nfg,
    write_nfg,
)
from tests.agents.test_cce import GAMES
from tests.agents.test_cce import cce_gap as brute_cce_gap

PD_OUTCOMES = '''NFG 1 R "Prisoner's dilemma" { "Player 1" "Player 2" }
{ { "C" "D" }
{ "C" "D" }
}
""

{
{ "" 9, 8 }
{ "" 0, 10 }
}
1 0 2 1
'''


@pytest.mark.parametrize("game", [*BUILTIN.values(), random_game(3, 2, 7)], ids=lambda g: g.name)
def test_a_game_survives_a_round_trip_through_an_nfg_file(game: Game, tmp_path: Path) -> None:
    path = tmp_path / "g.nfg"
    write_nfg(game, path)
    back = read_nfg(path)
    assert back.name == game.name and np.array_equal(back.payoffs, game.payoffs)


def test_the_outcome_version_and_the_profile_order(tmp_path: Path) -> None:
    """Gambit lists profiles with the first player's strategy changing fastest."""
    path = tmp_path / "pd.nfg"
    path.write_text(PD_OUTCOMES, encoding="utf-8")
    game = read_nfg(path)
    assert game.n_actions == (2, 2)
    assert game.payoffs[:, 0, 0].tolist() == [9.0, 8.0]  # (C, C): outcome 1
    assert game.payoffs[:, 1, 0].tolist() == [0.0, 0.0]  # (D, C): the null outcome
    assert game.payoffs[:, 0, 1].tolist() == [0.0, 10.0]  # (C, D): outcome 2


@pytest.mark.parametrize(("text", "where"), [
    ('NFG 2 R "x" { "a" "b" } { 2 2 }\n1 1 1 1 1 1 1 1\n', "g.nfg:1: expected '1'"),
    ('NFG 1 R "x" { "a" "b" }\n{ 2 }\n1 1\n', "g.nfg:2: 2 players but 1 strategy counts"),
    ('NFG 1 R "x" { "a" "b" } { 2 2 }\n1 1 1 1\n1 1 x 1\n', "g.nfg:3: expected a number"),
    ('NFG 1 R "x" { "a" "b" } { 2 2 }\n1 1 1 1\n', "the file ends early"),
    ('NFG 1 R "x" { "a" "b" } { 1 1 }\n1 1 9\n', "g.nfg:2: unexpected '9'"),
])
def test_a_malformed_file_is_refused_with_its_line(text: str, where: str,
                                                   tmp_path: Path) -> None:
    path = tmp_path / "g.nfg"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(GameError, match=where):
        read_nfg(path)


@pytest.mark.parametrize("name", sorted(GAMES))
def test_the_cce_gap_agrees_with_its_definition(name: str) -> None:
    own_first = GAMES[name]()
    n = len(own_first)
    # The test games index each player's own action first; the game, every player in order.
    full = np.stack([np.moveaxis(own_first[i], 0, i) for i in range(n)])
    game = Game(name, full)
    rng = np.random.default_rng(3)
    plays = np.stack([rng.integers(a, size=500) for a in game.n_actions], axis=1)
    z = joint_distribution(game, plays)
    sparse = {tuple(int(x) for x in a): float(z[tuple(a)]) for a in np.argwhere(z > 0)}
    assert cce_gap(game, z) == pytest.approx(max(0.0, brute_cce_gap(own_first, sparse)))
    assert ce_gap(game, z) >= cce_gap(game, z) - 1e-12


def test_a_pure_nash_equilibrium_has_no_gap() -> None:
    game = BUILTIN["coordination"]
    z = joint_distribution(game, np.array([[0, 0]] * 10))
    assert cce_gap(game, z) == 0.0 and ce_gap(game, z) == 0.0
