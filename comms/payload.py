"""Payloads: what a scenario puts in a message, as named NumPy arrays and scalars.

A payload is a ``dict[str, value]`` where a value is a NumPy array (numeric or boolean,
at most :data:`MAX_ARRAY_ITEMS` items), a Python ``float``, ``int``, ``bool`` or ``str``.
On the wire it is a plain msgpack map; an array travels as ``{"dtype": "<f8", "shape":
[2], "data": <raw little-endian bytes>}``, so any msgpack library in any language decodes
it. Floats must be finite. Arrays decoded from the wire are read-only.

A scenario describes each of its payloads with :class:`Fields` (name → :class:`Field`),
and the runtime checks every payload it receives against them (:func:`check`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

#: A scenario's payload: named arrays and scalars.
Payload = dict[str, Any]

MAX_ARRAY_ITEMS = 1 << 16
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]{0,63}$")
_DTYPES = frozenset(("<f8", "<f4", "<i8", "<i4", "|i1", "|u1", "|b1", "<u4", "<u8"))


def _array_from_wire(value: Mapping[str, Any]) -> np.ndarray:
    if value.keys() != {"dtype", "shape", "data"}:
        raise ValueError("an array is a map of exactly dtype, shape and data")
    dtype, shape, data = value["dtype"], value["shape"], value["data"]
    if dtype not in _DTYPES:
        raise ValueError(f"array dtype {dtype!r} is not one of {sorted(_DTYPES)}")
    if not isinstance(shape, list) or not all(isinstance(s, int) and s >= 0 for s in shape):
        raise ValueError(f"array shape must be a list of sizes, got {shape!r}")
    items = math.prod(shape)
    if items > MAX_ARRAY_ITEMS:
        raise ValueError(f"array of {items} items is over the limit of {MAX_ARRAY_ITEMS}")
    dt = np.dtype(dtype)
    if not isinstance(data, bytes) or len(data) != items * dt.itemsize:
        raise ValueError(f"array data must be {items * dt.itemsize} raw bytes")
    arr = np.frombuffer(data, dtype=dt).reshape(shape)
    if dt.kind == "f" and not np.isfinite(arr).all():
        raise ValueError("array holds NaN or infinity")
    return arr


def _array_to_wire(arr: np.ndarray) -> dict[str, Any]:
    a = np.ascontiguousarray(arr)
    if a.dtype.byteorder == ">":
        a = a.astype(a.dtype.newbyteorder("<"))
    return {"dtype": a.dtype.str, "shape": list(a.shape), "data": a.tobytes()}


def from_wire(value: Any) -> Payload:
    """A payload decoded from its msgpack map, validated; raises ValueError."""
    if not isinstance(value, dict):
        raise ValueError(f"a payload is a map, got {type(value).__name__}")
    out: Payload = {}
    for name, v in value.items():
        if not isinstance(name, str) or not _NAME.match(name):
            raise ValueError(f"payload field name {name!r} is not an identifier")
        if isinstance(v, dict):
            try:
                out[name] = _array_from_wire(v)
            except ValueError as exc:
                raise ValueError(f"{name}: {exc}") from exc
        elif isinstance(v, np.ndarray):  # built in this process, not from the wire
            out[name] = v
        elif isinstance(v, float) and not math.isfinite(v):
            raise ValueError(f"{name}: NaN or infinity")
        elif isinstance(v, bool | int | float | str):
            out[name] = v
        else:
            raise ValueError(f"{name}: {type(v).__name__} is not an array or a scalar")
    return out


def to_wire(payload: Payload) -> dict[str, Any]:
    """A payload as a msgpack-ready map (arrays as dtype, shape and bytes)."""
    out: dict[str, Any] = {}
    for name, v in payload.items():
        if isinstance(v, np.ndarray):
            out[name] = _array_to_wire(v)
        elif isinstance(v, np.generic):
            out[name] = v.item()
        else:
            out[name] = v
    return out


@dataclass(frozen=True, slots=True)
class Field:
    """One field of a payload: its kind (``"f"`` float, ``"i"`` integer, ``"b"`` bool,
    ``"s"`` text), its shape (``()`` for a scalar) and, for integers, the range
    ``[low, high)``."""

    kind: str
    shape: tuple[int, ...] = ()
    low: int | None = None
    high: int | None = None


Fields = Mapping[str, Field]


def _kind_of(value: Any) -> tuple[str, tuple[int, ...]]:
    if isinstance(value, np.ndarray):
        kind = {"f": "f", "i": "i", "u": "i", "b": "b"}.get(value.dtype.kind, "?")
        return kind, tuple(value.shape)
    if isinstance(value, bool):
        return "b", ()
    if isinstance(value, int):
        return "i", ()
    if isinstance(value, float):
        return "f", ()
    return "s", ()


def check(payload: Payload, fields: Fields, partial: bool = False) -> str | None:
    """Why ``payload`` does not fit ``fields`` (every field, nothing else; with
    ``partial``, some of them), or None."""
    if not (payload.keys() <= fields.keys() if partial else payload.keys() == fields.keys()):
        missing, extra = sorted(fields.keys() - payload.keys()), sorted(
            payload.keys() - fields.keys())
        return f"fields: missing {missing}, unexpected {extra}"
    for name, value in payload.items():
        spec = fields[name]
        kind, shape = _kind_of(value)
        if kind != spec.kind and not (spec.kind == "f" and kind == "i" and not shape):
            return f"{name}: expected kind {spec.kind!r}, got {kind!r}"
        if shape != spec.shape:
            return f"{name}: expected shape {spec.shape}, got {shape}"
        if spec.kind == "i":
            arr = np.asarray(value)
            if spec.low is not None and (arr < spec.low).any():
                return f"{name}: below {spec.low}"
            if spec.high is not None and (arr >= spec.high).any():
                return f"{name}: not below {spec.high}"
    return None


def same(a: Payload, b: Payload) -> bool:
    """Whether two payloads hold the same names and the same values, bit for bit."""
    if a.keys() != b.keys():
        return False
    for name, x in a.items():
        y = b[name]
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            if not np.array_equal(np.asarray(x), np.asarray(y)):
                return False
        elif x != y or type(x) is not type(y):
            return False
    return True


@dataclass(frozen=True, slots=True)
class Schema:
    """The payloads of one scenario, named and versioned (a breaking change of any of them
    is a new version).

    Attributes:
        name: the scenario's schema name, e.g. ``"honeypot"``.
        version: its version.
        obs: what the world tells an agent of what it senses.
        action: what an agent sends the world.
        share: what an agent shares with its peers.
        report: what an agent reports of its learning beside its action (recorded).
        record: the columns the world records per agent and tick.
    """

    name: str
    version: int
    obs: Fields
    action: Fields
    share: Fields
    report: Fields
    record: Fields
