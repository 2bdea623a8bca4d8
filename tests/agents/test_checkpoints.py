"""Checkpoints: what was saved comes back; written durably off the event loop, in order."""

from __future__ import annotations

import threading
from pathlib import Path

import msgpack
import numpy as np
import pytest

from agents.checkpoints import Checkpoints, read_checkpoint, write_checkpoint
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
    assert sorted(p.name for p in (tmp_path / "ck").iterdir()) == ["agent-3.ckpt"]


def test_the_disk_is_written_on_another_thread(tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    threads: list[str] = []
    real = Path.open

    def spy(self: Path, *args: object, **kwargs: object) -> object:
        threads.append(threading.current_thread().name)
        return real(self, *args, **kwargs)  # type: ignore[call-overload]

    monkeypatch.setattr(Path, "open", spy)
    saves = Checkpoints(tmp_path, "run-a")
    saves.save(0, {"t": 1}, 0, 0)
    saves.close()
    assert threads and all(t.startswith("checkpoints") for t in threads)
    assert read_checkpoint(tmp_path / "agent-0.ckpt")[2] == 0


def test_a_failed_write_is_raised_at_the_next_save(tmp_path: Path) -> None:
    folder = tmp_path / "ck"
    saves = Checkpoints(folder, "run-a")
    folder.rmdir()  # nowhere to write
    saves.save(0, {"t": 1}, 0, 0)
    with pytest.raises(FileNotFoundError):
        saves.save(0, {"t": 2}, 0, 10)
    saves.close()
