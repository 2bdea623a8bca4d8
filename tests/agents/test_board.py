"""The board of a process's agents answers each of them as an inbox of its own would."""

from __future__ import annotations

import random
from pathlib import Path

import pytest

from agents.board import Board
from agents.inbox import Inbox
from comms.messages import Share
from comms.params import NetworkParams
from experiments.config import ExperimentConfig
from experiments.processes import run_in_memory


def _share(agent: int, tick: int, x: float, said_ahead: bool) -> Share:
    return Share(schema_name="test", schema_version=1, episode=0, tick=tick, agent=agent,
                 data={"x": x}, said_ahead=said_ahead)


def _views_agree(board: Board, boxes: dict[int, Inbox], present: set[int]) -> None:
    for i, box in boxes.items():
        view, tick = board.views[i], box.tick
        assert view.tick == tick
        assert view.heard(tick) == box.heard(tick), (i, tick)
        assert view.used(tick) == box.used(tick), (i, tick)
        expected = box.expected(tick, present)
        assert view.expected(tick, present) == expected
        assert view.missing(tick, expected) == box.missing(tick, expected)
        assert {s: c.row(s) for s, c in view.counts.items()} == {
            s: c.row(s) for s, c in box.counts.items()}, (i, tick)


@pytest.mark.parametrize("seed", range(40))
def test_each_agent_hears_through_the_board_what_its_own_inbox_would(seed: int) -> None:
    rng = random.Random(seed)
    n, hosted = 6, [1, 2, 4]
    board = Board(n, hosted)
    boxes = {i: Inbox(me=i, n=n, network=NetworkParams(), impairment=None) for i in hosted}
    present = set(range(n)) - {rng.randrange(n)}
    for _ in range(300):
        low = min(b.tick for b in boxes.values())
        if rng.random() < 0.3:  # an agent moves on, never more than a tick ahead of any
            i = rng.choice(hosted)
            if boxes[i].tick <= low:
                tick = boxes[i].tick + 1
                boxes[i].advance(tick)
                board.views[i].advance(tick)
        elif rng.random() < 0.05:
            before = low - rng.randrange(3)
            for box in boxes.values():
                box.forget(before)
            board.views[rng.choice(hosted)].forget(before)
        else:  # a share, sent again at times (the same data), late at times, or ahead
            src, tick = rng.randrange(n), max(0, low + rng.randrange(-2, 3))
            msg = _share(src, tick, float(rng.randrange(3)), rng.random() < 0.5)
            assert not board.ahead_of_all(tick)
            took = [box.arrive(msg) for i, box in boxes.items() if i != src]
            assert board.arrive(msg) == any(took)
        _views_agree(board, boxes, present)


def test_only_a_share_beyond_every_agent_here_is_too_far_ahead() -> None:
    board = Board(3, [0, 1])
    board.views[0].advance(4)
    assert not board.ahead_of_all(3)  # too far for agent 1 (not begun), not for agent 0
    assert not board.ahead_of_all(6)
    assert board.ahead_of_all(7)


async def test_a_run_hosting_its_agents_together_equals_one_process_each(
        tmp_path: Path) -> None:
    cfg = ExperimentConfig.model_validate({"seed": 5, "world": {"max_time_s": 3.0}})
    alone = await run_in_memory(cfg, tmp_path / "alone", agents_per_process=1)
    together = await run_in_memory(cfg, tmp_path / "together", agents_per_process=4)
    assert alone.complete and together.complete
    for name in ("trace.csv", "decisions.csv"):
        assert (tmp_path / "alone" / name).read_bytes() == (
            tmp_path / "together" / name).read_bytes(), name
    assert alone.world["links"] == together.world["links"]
