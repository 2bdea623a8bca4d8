"""Each hosted agent's checkpoint: its learning state, saved durably, resumed on a rejoin.

A checkpoint is one msgpack map of the run, the episode, the tick and the agent's
:meth:`~agents.protocol.Agent.save` as a payload on the wire (:mod:`comms.payload`). The
state is encoded on the caller's thread, at the tick it belongs to; the file is written,
synced, renamed into place and its folder synced on a thread of its own (a crash or a
power cut leaves the old checkpoint or the new one, never half of one), so that a tick
does not wait for the disk (about 0.8 ms a checkpoint on this kind of machine).
"""

from __future__ import annotations

import os
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import BinaryIO

import msgpack

from comms.payload import Payload, from_wire, to_wire


def checkpoint_bytes(state: Payload, run: str, episode: int, tick: int) -> bytes:
    """An agent's state of ``tick`` as a checkpoint's bytes."""
    return msgpack.packb({"run": run, "episode": episode, "tick": tick,
                          "state": to_wire(state)}, use_bin_type=True)


def write_checkpoint(file: Path | BinaryIO, state: Payload, run: str, episode: int,
                     tick: int) -> None:
    """Write :func:`checkpoint_bytes` to ``file`` (not durably: see :class:`Checkpoints`)."""
    data = checkpoint_bytes(state, run, episode, tick)
    if isinstance(file, Path):
        file.write_bytes(data)
    else:
        file.write(data)


def read_checkpoint(file: Path | BinaryIO) -> tuple[str, int, int, Payload]:
    """``(run, episode, tick, state)`` of a :func:`write_checkpoint`, the state as it was
    given (its arrays read-only).

    Raises:
        OSError: the file cannot be read.
        ValueError: it is not a checkpoint.
    """
    data = file.read_bytes() if isinstance(file, Path) else file.read()
    try:
        saved = msgpack.unpackb(data, raw=False, strict_map_key=True)
        run, episode, tick = saved["run"], saved["episode"], saved["tick"]
        if type(run) is not str or type(episode) is not int or type(tick) is not int:
            raise TypeError("run, episode or tick of the wrong type")
        return run, episode, tick, from_wire(saved["state"])
    except (msgpack.UnpackException, ValueError, TypeError, KeyError) as exc:
        raise ValueError(f"not a checkpoint: {exc}") from exc


def _write_durably(path: Path, data: bytes) -> None:
    """``data`` in ``path``: written and synced under another name, renamed into place,
    the folder synced."""
    tmp = path.with_suffix(".tmp")
    with tmp.open("wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    folder = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(folder)
    finally:
        os.close(folder)


class Checkpoints:
    """The checkpoints of the agents of one process, in ``folder``, written in the order
    saved by one thread. A write that failed raises at the next save or at
    :meth:`close` (a disk error stops the process, as it would have in the tick)."""

    def __init__(self, folder: Path, run: str) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        self.folder, self.run = folder, run
        self._writer = ThreadPoolExecutor(max_workers=1, thread_name_prefix="checkpoints")
        self._writing: dict[int, Future[None]] = {}

    def path(self, agent: int) -> Path:
        """Agent ``agent``'s checkpoint file."""
        return self.folder / f"agent-{agent}.ckpt"

    def save(self, agent: int, state: Payload, episode: int, tick: int) -> None:
        """Save ``state`` (encoded now: the agent may change it after this returns)."""
        data = checkpoint_bytes(state, self.run, episode, tick)
        self._settle(agent)
        self._writing[agent] = self._writer.submit(_write_durably, self.path(agent), data)

    def read(self, agent: int) -> tuple[str, int, int, Payload] | None:
        """Agent ``agent``'s checkpoint, its last save written first; None where it has
        none. Raises as :func:`read_checkpoint`."""
        self._settle(agent)
        path = self.path(agent)
        return read_checkpoint(path) if path.exists() else None

    def _settle(self, agent: int) -> None:
        """Wait for agent ``agent``'s write in flight, raising what it raised."""
        writing = self._writing.pop(agent, None)
        if writing is not None:
            writing.result()

    def close(self) -> None:
        """Wait for every write in flight; raise the first that failed."""
        self._writer.shutdown(wait=True)
        for agent in list(self._writing):
            self._settle(agent)
