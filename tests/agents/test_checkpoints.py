"""Checkpoints: what was saved comes back; written durably off the event loop, in order;
what a write cut short leaves."""

from __future__ import annotations

import threading
from pathlib import Path

import msgpack
import numpy as np
import pytest

from agents import checkpoints
from agents.checkpoints import Checkpoints, _parsed, _unframed, read_checkpoint, write_checkpoint
from comms.payload import same


def test_a_checkpoint_gives_back_what_was_saved(tmp_path: Path) -> None:
    state = {"t": 41, "regret": np.linspace(-1.0, 1.0, 36).reshape(1, 1, 36),
             "last": 3, "rate": 0.25}
    path = tmp_path / "agent-0.ckpt"
    write_checkpoint(path, state, "run-a", 2, 40)
    run, episode, tick, back = read_checkpoint(path)
    assert (run, episode, tick) == ("run-a", 2, 40)
    assert back.keys() == state.keys() and same(back, {**state})


@pytest.mark.parametrize("content", [b"", b"\x00\x01garbage", msgpack.packb([1, 2]),
                                     msgpack.packb({"run": "r", "episode": 0}),
                                     msgpack.packb({"run": 1, "episode": 0, "tick": 0,
                                                    "state": {}}),
                                     msgpack.packb({"run": "r", "episode": 0, "tick": 0,
                                                    "state": {"x": {"dtype": "<f8"}}})])
def test_a_damaged_checkpoint_is_a_value_error(tmp_path: Path, content: bytes) -> None:
    path = tmp_path / "agent-0.ckpt"
    path.write_bytes(content)
    with pytest.raises(ValueError, match="not a checkpoint"):
        read_checkpoint(path)


def test_a_save_is_read_back_after_it_is_written(tmp_path: Path) -> None:
    saves = Checkpoints(tmp_path / "ck", "run-a")
    regret = np.arange(6.0)
    saves.save(3, {"regret": regret}, 1, 10)
    regret[:] = -1.0  # the agent changes its state after the save: the save holds
    saves.save(3, {"regret": np.arange(6.0) * 2}, 1, 20)
    saved = saves.read(3)
    assert saved is not None and saved[:3] == ("run-a", 1, 20)
    assert same(saved[3], {"regret": np.arange(6.0) * 2})
    assert saves.read(4) is None
    saves.close()
    assert sorted(p.name for p in (tmp_path / "ck").iterdir()) == [
        "agent-3.a.ckpt", "agent-3.b.ckpt"]


def _ticks_saved(saves: Checkpoints, agent: int) -> list[int | None]:
    """The tick of the checkpoint in each of an agent's two files (None: no whole one)."""
    out: list[int | None] = []
    for path in saves.paths(agent):
        frame = _unframed(path) if path.exists() else None
        out.append(None if frame is None else _parsed(frame[1])[2])
    return out


def test_a_write_cut_short_leaves_the_checkpoint_before(tmp_path: Path) -> None:
    """A crash in the middle of a write breaks only the file written: the newest whole
    checkpoint is read back, whatever is left of the broken one."""
    saves = Checkpoints(tmp_path, "run-a")
    for tick in (10, 20, 30):
        saves.save(0, {"t": tick}, 0, tick)
    saves.close()
    assert _ticks_saved(saves, 0) == [30, 20]
    newest = saves.paths(0)[0]
    whole = newest.read_bytes()
    for cut in (3, len(whole) // 2, len(whole) - 1):
        newest.write_bytes(whole[:cut])
        assert Checkpoints(tmp_path, "run-a").read(0) == ("run-a", 0, 20, {"t": 20})
    newest.write_bytes(whole[:-1] + bytes([whole[-1] ^ 1]))  # torn within a sector
    assert Checkpoints(tmp_path, "run-a").read(0) == ("run-a", 0, 20, {"t": 20})


def test_a_restarted_process_writes_over_the_older_checkpoint(tmp_path: Path) -> None:
    """A process that starts again goes on from the checkpoints it finds: it writes over
    the older one (or a broken one), never over the newest whole one."""
    first = Checkpoints(tmp_path, "run-a")
    for tick in (10, 20, 30):
        first.save(0, {"t": tick}, 0, tick)
    first.close()  # the newest, 30, in the first file
    again = Checkpoints(tmp_path, "run-a")
    again.save(0, {"t": 40}, 0, 40)
    again.close()
    assert _ticks_saved(again, 0) == [30, 40]
    again.paths(0)[1].write_bytes(b"broken")  # the newest broken: 30 is the one left
    third = Checkpoints(tmp_path, "run-a")
    assert third.read(0) == ("run-a", 0, 30, {"t": 30})
    third.save(0, {"t": 50}, 0, 50)
    third.close()
    assert _ticks_saved(third, 0) == [30, 50]


def test_checkpoint_files_without_a_whole_one_are_a_value_error(tmp_path: Path) -> None:
    saves = Checkpoints(tmp_path, "run-a")
    saves.paths(0)[0].write_bytes(b"\x93 not a checkpoint")
    with pytest.raises(ValueError, match=r"not a checkpoint: no whole one in agent-0\.a\.ckpt"):
        saves.read(0)


def test_the_disk_is_written_on_another_thread(tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    threads: list[str] = []
    real = checkpoints._overwrite_durably

    def spy(path: Path, data: bytes) -> None:
        threads.append(threading.current_thread().name)
        real(path, data)

    monkeypatch.setattr(checkpoints, "_overwrite_durably", spy)
    saves = Checkpoints(tmp_path, "run-a")
    saves.save(0, {"t": 1}, 0, 0)
    saves.close()
    assert threads and all(t.startswith("checkpoints") for t in threads)
    assert Checkpoints(tmp_path, "run-a").read(0) == ("run-a", 0, 0, {"t": 1})


def test_a_failed_write_is_raised_at_the_next_save(tmp_path: Path) -> None:
    folder = tmp_path / "ck"
    saves = Checkpoints(folder, "run-a")
    folder.rmdir()  # nowhere to write
    saves.save(0, {"t": 1}, 0, 0)
    with pytest.raises(FileNotFoundError):
        saves.save(0, {"t": 2}, 0, 10)
    saves.close()
