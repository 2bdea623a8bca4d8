"""The repeated-game world: what it tells a player, its rule for a late one, its record."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from experiments.scenarios.matrix.world import MatrixParams, MatrixWorld


def test_a_player_hears_its_own_payoff_and_nothing_of_the_others() -> None:
    world = MatrixWorld(MatrixParams(game="shapley", rounds=3))
    world.reset(0)
    world.step([{"play": 0}, {"play": 1}])
    assert world.observe(0) == {"round": 1, "payoff": 1.0}
    assert world.observe(1) == {"round": 1, "payoff": 0.0}


def test_a_late_player_repeats_its_last_play_and_the_gap_is_recorded() -> None:
    world = MatrixWorld(MatrixParams(game="matching-pennies", rounds=3))
    world.reset(0)
    assert world.record()["play"].tolist() == [-1, -1]
    world.step([{"play": 1}, {"play": 0}])
    world.step([None, {"play": 1}])
    rec = world.record()
    assert rec["play"].tolist() == [1, 1] and rec["payoff"].tolist() == [1.0, -1.0]
    # Two rounds, (1, 0) and (1, 1): player 0 would have gained 2 in round 1 by playing 0.
    assert rec["cce_gap"][0] == pytest.approx(max(0.0, (2.0 - 2.0) / 2, 2.0 / 2))
    world.step([None, None])
    assert world.done()


def test_an_unknown_game_or_a_bad_file_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValidationError, match="choose one of"):
        MatrixParams(game="chess")
    bad = tmp_path / "bad.nfg"
    bad.write_text('NFG 1 R "x" { "a" } { 2 }\n1 oops\n', encoding="utf-8")
    with pytest.raises(ValidationError, match=r"bad.nfg:2: expected a number"):
        MatrixParams(game=str(bad))


def test_a_random_game_is_its_seed() -> None:
    a, b = MatrixParams(game="random", game_seed=4).load(), MatrixParams(game="random",
                                                                         game_seed=4).load()
    assert np.array_equal(a.payoffs, b.payoffs) and a.n_players == 3
