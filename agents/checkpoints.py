"""Each hosted agent's checkpoint: its learning state, saved durably, resumed on a rejoin.

A checkpoint is one msgpack map of the run, the episode, the tick and the agent's
:meth:`~agents.protocol.Agent.save` as a payload on the wire (:mod:`comms.payload`). The
state is encoded on the caller's thread, at the tick it belongs to, and written on a thread
of its own, so that a tick does not wait for the disk. An agent's checkpoints go to two
files in turn (``agent-<i>.a.ckpt``, ``agent-<i>.b.ckpt``), each overwritten in place and
synced, framed by a header with a sequence number, the length and a CRC-32; the newest
whole one is read back. A crash or a power cut in the middle of a write leaves that file's
frame broken and the other file's intact: the old checkpoint or the new one, never half
of one. Overwriting a file that exists costs the writer a sixth of the CPU of writing a
new one, syncing it, renaming it into place and syncing the folder (30-40 µs against
230 µs a checkpoint, measured on this kind of machine).
"""

from __future__ import annotations

import os
import struct
import zlib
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
    return _parsed(file.read_bytes() if isinstance(file, Path) else file.read())


def _parsed(data: bytes) -> tuple[str, int, int, Payload]:
    """:func:`read_checkpoint` of a checkpoint's bytes."""
    try:
        saved = msgpack.unpackb(data, raw=False, strict_map_key=True)
        run, episode, tick = saved["run"], saved["episode"], saved["tick"]
        if type(run) is not str or type(episode) is not int or type(tick) is not int:
            raise TypeError("run, episode or tick of the wrong type")
        return run, episode, tick, from_wire(saved["state"])
    except (msgpack.UnpackException, ValueError, TypeError, KeyError) as exc:
        raise ValueError(f"not a checkpoint: {exc}") from exc


#: A checkpoint file's frame: magic, version, sequence number, length, CRC-32 of the
#: checkpoint's bytes, which follow it (a longer frame's old tail after them is ignored).
_FRAME = struct.Struct("<4sBQII")
_MAGIC, _VERSION = b"DNCK", 1
_SLOTS = ("a", "b")


def _framed(data: bytes, seq: int) -> bytes:
    return _FRAME.pack(_MAGIC, _VERSION, seq, len(data), zlib.crc32(data)) + data


def _unframed(path: Path) -> tuple[int, bytes] | None:
    """The sequence number and checkpoint bytes of a checkpoint file, or None where it
    holds no whole frame; raises OSError where it cannot be read."""
    raw = path.read_bytes()
    if len(raw) < _FRAME.size:
        return None
    magic, version, seq, length, crc = _FRAME.unpack_from(raw)
    data = raw[_FRAME.size:_FRAME.size + length]
    if (magic, version) != (_MAGIC, _VERSION) or len(data) != length or zlib.crc32(data) != crc:
        return None
    return seq, data


def _overwrite_durably(path: Path, data: bytes) -> None:
    """``data`` at the start of ``path``, synced (a new file's folder synced too)."""
    try:
        fd, new = os.open(path, os.O_WRONLY), False
    except FileNotFoundError:
        fd, new = os.open(path, os.O_WRONLY | os.O_CREAT, 0o644), True
    try:
        os.pwrite(fd, data, 0)
        os.fsync(fd)
    finally:
        os.close(fd)
    if new:
        folder = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(folder)
        finally:
            os.close(folder)


def _whole(paths: tuple[Path, Path]) -> list[tuple[int, int, bytes]]:
    """The whole checkpoints in an agent's two files: sequence number, which file, bytes."""
    return [(f[0], k, f[1]) for k, p in enumerate(paths)
            if p.exists() and (f := _unframed(p)) is not None]


def _after(paths: tuple[Path, Path]) -> tuple[int, int]:
    """Which of two checkpoint files to write next, and the sequence number: the one
    without the newest whole checkpoint, after its number."""
    whole = _whole(paths)
    if not whole:
        return 0, 1
    seq, newest, _ = max(whole)
    return 1 - newest, seq + 1


class Checkpoints:
    """The checkpoints of the agents of one process, in ``folder``, written in the order
    saved by one thread. A write that failed raises at the next save or at
    :meth:`close` (a disk error stops the process, as it would have in the tick)."""

    def __init__(self, folder: Path, run: str) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        self.folder, self.run = folder, run
        self._writer = ThreadPoolExecutor(max_workers=1, thread_name_prefix="checkpoints")
        self._writing: dict[int, Future[None]] = {}
        self._next: dict[int, tuple[int, int]] = {}  # per agent: the file, sequence number

    def paths(self, agent: int) -> tuple[Path, Path]:
        """Agent ``agent``'s two checkpoint files."""
        a, b = (self.folder / f"agent-{agent}.{slot}.ckpt" for slot in _SLOTS)
        return a, b

    def save(self, agent: int, state: Payload, episode: int, tick: int) -> None:
        """Save ``state`` (encoded now: the agent may change it after this returns)."""
        data = checkpoint_bytes(state, self.run, episode, tick)
        self._settle(agent)
        self._writing[agent] = self._writer.submit(self._write, agent, data)

    def read(self, agent: int) -> tuple[str, int, int, Payload] | None:
        """Agent ``agent``'s newest whole checkpoint, its last save written first; None
        where it has none. Raises as :func:`read_checkpoint`, and ValueError where neither
        of its files holds a whole one."""
        self._settle(agent)
        paths = self.paths(agent)
        whole = _whole(paths)
        if whole:
            return _parsed(max(whole)[2])
        present = [p.name for p in paths if p.exists()]
        if present:
            raise ValueError(f"not a checkpoint: no whole one in {' or '.join(present)}")
        return None

    def _write(self, agent: int, data: bytes) -> None:
        """Write ``data`` over agent ``agent``'s older checkpoint file (on the writer's
        thread: this process's first write of it reads which one that is)."""
        paths = self.paths(agent)
        slot, seq = self._next.get(agent) or _after(paths)
        _overwrite_durably(paths[slot], _framed(data, seq))
        self._next[agent] = (1 - slot, seq + 1)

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
