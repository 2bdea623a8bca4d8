"""Writing results to files that pandas opens: CSV tables and JSON, written atomically.

A file is first written beside its destination and renamed into place, so a crash never
leaves a half-written file that looks whole.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import tempfile
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from experiments.errors import ExperimentError


def check_folder(path: Path, flag: str, given: Path | None = None) -> Path:
    """Make the folder ``path`` if needed and check that a file can be written in it, or
    raise an :class:`ExperimentError` naming ``flag``, the path given (``given``, else
    ``path``) and the reason: an output that cannot be written is refused before any
    work."""
    shown = given or path
    existing = next((p for p in (path, *path.parents) if p.exists()), None)
    if existing is not None and not existing.is_dir():
        raise ExperimentError(f"{flag} {shown}: {existing} is a file, not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as exc:
        raise ExperimentError(f"{flag} {shown}: cannot write in {path}: "
                              f"{exc.strerror or exc}") from exc
    return path


def check_file(path: Path, flag: str) -> Path:
    """Check that the file ``path`` can be written (its folder made, the file not a
    folder), or raise an :class:`ExperimentError` naming ``flag``, the path and why."""
    if path.is_dir():
        raise ExperimentError(f"{flag} {path}: is a folder; give a file name")
    check_folder(path.parent, flag, path)
    if path.exists() and not os.access(path, os.W_OK):
        raise ExperimentError(f"{flag} {path}: cannot write there: permission denied")
    return path


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and an atomic rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _json_safe(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_json(path: Path, document: Any) -> None:
    """Write a JSON document atomically (NaN and infinities become null)."""
    write_atomic(path, json.dumps(_json_safe(document), indent=2, allow_nan=False) + "\n")


def csv_text(columns: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    """A CSV document with a header row."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    writer.writerows(rows)
    return buf.getvalue()
