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
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Annotated, Any

import numpy as np
from msgspec import Meta, Struct

#: A scenario's payload: named arrays and scalars.
Payload = dict[str, Any]

MAX_ARRAY_ITEMS = 1 << 16
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]{0,63}$")
#: The dtypes an array may have on the wire, by name: the dtype, its item size, whether
#: it holds floats (checked finite).
_DTYPES: dict[str, tuple[np.dtype[Any], int, bool]] = {
    d: (np.dtype(d), np.dtype(d).itemsize, np.dtype(d).kind == "f")
    for d in ("<f8", "<f4", "<i8", "<i4", "|i1", "|u1", "|b1", "<u4", "<u8")}
#: The wire's name of each of those dtypes (little-endian, or without a byte order).
_WIRE_NAMES: dict[np.dtype[Any], str] = {dt: name for name, (dt, _, _) in _DTYPES.items()}
_KNOWN_NAMES: set[str] = set()  # names already checked (a run uses a few dozen)


class WireArray(Struct, frozen=True, forbid_unknown_fields=True):
    """An array as a message's payload has it on the wire, decoded by the codec (its
    dtype, shape and bytes are checked as it becomes an array: :func:`arrays_from_wire`)."""

    dtype: str
    shape: list[int]
    data: bytes


#: A payload as the codec decodes it from a message: its values scalars (floats finite)
#: or :class:`WireArray`, checked in C as the message's own fields are.
WirePayload = dict[str, int | Annotated[float, Meta(ge=-sys.float_info.max,
                                                    le=sys.float_info.max)]
                   | bool | str | WireArray]


def arrays_from_wire(payload: dict[str, Any]) -> None:
    """Check the field names of a payload just decoded (:data:`WirePayload`) and make its
    :class:`WireArray` values NumPy arrays, in place (read-only); raises ValueError for
    a name that is not an identifier, or an array whose dtype, shape or size is wrong, or
    that holds NaN or infinity."""
    for name, v in payload.items():
        if name not in _KNOWN_NAMES:
            _check_name(name)
        if type(v) is WireArray:
            try:
                payload[name] = _array(v.dtype, v.shape, v.data)
            except ValueError as exc:
                raise ValueError(f"{name}: {exc}") from exc


def _array_from_wire(value: Mapping[str, Any]) -> np.ndarray:
    name, shape, data = value.get("dtype"), value.get("shape"), value.get("data")
    if len(value) != 3 or data is None or shape is None:
        raise ValueError("an array is a map of exactly dtype, shape and data")
    return _array(name, shape, data)


def _array(name: Any, shape: Any, data: Any) -> np.ndarray:
    """The array of a wire's dtype name, shape and bytes, checked."""
    known = _DTYPES.get(name) if type(name) is str else None
    if known is None:
        raise ValueError(f"array dtype {name!r} is not one of {sorted(_DTYPES)}")
    dt, itemsize, floats = known
    if type(shape) is list and len(shape) == 1 and type(shape[0]) is int and shape[0] >= 0:
        items = shape[0]  # the common case: a vector
    elif type(shape) is list and all(type(s) is int and s >= 0 for s in shape):
        items = math.prod(shape)
    else:
        raise ValueError(f"array shape must be a list of sizes, got {shape!r}")
    if items > MAX_ARRAY_ITEMS:
        raise ValueError(f"array of {items} items is over the limit of {MAX_ARRAY_ITEMS}")
    if type(data) is not bytes or len(data) != items * itemsize:
        raise ValueError(f"array data must be {items * itemsize} raw bytes")
    arr = np.frombuffer(data, dt)  # dtype not as a keyword: NumPy parses those slowly
    if floats and not (all(map(math.isfinite, arr.tolist())) if items <= 16
                               else bool(np.isfinite(arr).all())):
        raise ValueError("array holds NaN or infinity")
    return arr if len(shape) == 1 else arr.reshape(shape)


def array_to_wire(arr: np.ndarray) -> dict[str, Any]:
    """An array as the wire has it: dtype (little-endian), shape and raw bytes."""
    name = _WIRE_NAMES.get(arr.dtype)
    if name is None or not arr.flags.c_contiguous:  # made so, then named
        a = np.ascontiguousarray(arr)
        if a.dtype.byteorder == ">":
            a = a.astype(a.dtype.newbyteorder("<"))
        return {"dtype": a.dtype.str, "shape": list(a.shape), "data": a.tobytes()}
    return {"dtype": name, "shape": list(arr.shape), "data": arr.tobytes()}


def _check_name(name: Any) -> None:
    if name in _KNOWN_NAMES:
        return
    if not isinstance(name, str) or not _NAME.match(name):
        raise ValueError(f"payload field name {name!r} is not an identifier")
    if len(_KNOWN_NAMES) < 4096:
        _KNOWN_NAMES.add(name)


def from_wire(value: Any) -> Payload:
    """A payload decoded from its msgpack map, validated; raises ValueError."""
    if type(value) is not dict:
        raise ValueError(f"a payload is a map, got {type(value).__name__}")
    out: Payload = {}
    for name, v in value.items():
        if name not in _KNOWN_NAMES:
            _check_name(name)
        t = type(v)
        if t is float:
            if not math.isfinite(v):
                raise ValueError(f"{name}: NaN or infinity")
        elif t is dict:
            try:
                v = _array_from_wire(v)
            except ValueError as exc:
                raise ValueError(f"{name}: {exc}") from exc
        elif not (t is int or t is bool or t is str or t is np.ndarray):
            raise ValueError(f"{name}: {t.__name__} is not an array or a scalar")
        out[name] = v
    return out


def numpy_to_wire(value: Any) -> Any:
    """A NumPy value as msgpack takes it (an array as dtype, shape and bytes, a NumPy
    scalar as its Python twin); raises TypeError for anything else."""
    if isinstance(value, np.ndarray):
        return array_to_wire(value)
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"{type(value).__name__} cannot travel in a message")


def to_wire(payload: Payload) -> dict[str, Any]:
    """A payload as a msgpack-ready map (arrays as dtype, shape and bytes)."""
    out: dict[str, Any] = {}
    for name, v in payload.items():
        t = type(v)
        is_numpy = t is np.ndarray or isinstance(v, np.generic)
        out[name] = numpy_to_wire(v) if is_numpy else v
    return out


@dataclass(frozen=True, slots=True)
class Field:
    """One field of a payload: its kind (``"f"`` float, ``"i"`` integer, ``"b"`` bool,
    ``"s"`` text), its shape (``()`` for a scalar, None for an array of any shape) and, for
    integers, the range ``[low, high)``."""

    kind: str
    shape: tuple[int, ...] | None = ()
    low: int | None = None
    high: int | None = None


Fields = Mapping[str, Field]


_SCALAR_KINDS = {bool: "b", int: "i", float: "f", str: "s"}
_ARRAY_KINDS = {"f": "f", "i": "i", "u": "i", "b": "b"}


#: A field as :func:`check` reads it: the Python type of its scalars (None for an array
#: field), the dtype kinds of its arrays (none for a scalar field), its kind, shape and
#: range.
_Spec = tuple[Any, str, str, tuple[int, ...] | None, int | None, int | None]
_Compiled = dict[str, _Spec]
_COMPILED: dict[int, tuple[Fields, _Compiled]] = {}
_SCALAR_TYPES: dict[str, type] = {kind: t for t, kind in _SCALAR_KINDS.items()}


def _compiled(fields: Fields) -> _Compiled:
    """``fields`` as plain tuples by name, kept by Fields object (checked on every
    message)."""
    specs = {name: (_SCALAR_TYPES.get(f.kind) if f.shape == () else None,
                    "" if f.shape == () else "".join(dtype_kind for dtype_kind, kind
                                                     in _ARRAY_KINDS.items() if kind == f.kind),
                    f.kind, f.shape, f.low, f.high) for name, f in fields.items()}
    if len(_COMPILED) < 1024:
        _COMPILED[id(fields)] = (fields, specs)
    return specs


def check(payload: Payload, fields: Fields, partial: bool = False) -> str | None:
    """Why ``payload`` does not fit ``fields`` (every field, nothing else; with
    ``partial``, some of them), or None."""
    hit = _COMPILED.get(id(fields))
    specs = hit[1] if hit is not None and hit[0] is fields else _compiled(fields)
    if not _names_fit(payload, specs, partial):
        names, given = specs.keys(), payload.keys()
        return f"fields: missing {sorted(names - given)}, unexpected {sorted(given - names)}"
    for name, value in payload.items():
        spec = specs[name]
        t = type(value)
        if t is spec[0]:  # a scalar of the field's own type: in range?
            low, high = spec[4], spec[5]
            if (low is None or value >= low) and (high is None or value < high):
                continue
        elif (t is np.ndarray and value.dtype.kind in spec[1] and spec[4] is None
              and spec[5] is None and (value.shape == spec[3] or spec[3] is None)):
            continue  # an array of the field's kind and shape, without a range
        why = _refusal(name, value, spec)
        if why is not None:
            return why
    return None


def _names_fit(payload: Payload, specs: dict[str, _Spec], partial: bool) -> bool:
    """Whether every name of ``payload`` is a field's, and (but ``partial``) every field's
    is in it (as many names, each a field's: lookups, cheaper than comparing the keys as
    sets)."""
    if not partial and len(payload) != len(specs):
        return False
    for name in payload:  # noqa: SIM110 (compiled, a loop: all() of a generator is slower)
        if name not in specs:
            return False
    return True


def _refusal(name: str, value: Any, spec: _Spec) -> str | None:
    """Why field ``name`` of a payload may not hold ``value``, or None."""
    _, _, want, want_shape, low, high = spec
    t = type(value)
    if t is np.ndarray:
        kind, shape = _ARRAY_KINDS.get(value.dtype.kind, "?"), value.shape
    else:
        kind, shape = _SCALAR_KINDS.get(t, "?"), ()
    if kind != want and not (want == "f" and kind == "i" and not shape):
        return f"{name}: expected kind {want!r}, got {kind!r}"
    if shape != want_shape and not (want_shape is None and t is np.ndarray):
        return f"{name}: expected shape {want_shape}, got {shape}"
    if (low is None and high is None) or (shape and not value.size):
        return None
    least, most = (value, value) if not shape else (value.min(), value.max())
    if low is not None and least < low:
        return f"{name} = {least}: below {low} {_range(low, high)}"
    if high is not None and most >= high:
        return f"{name} = {most}: not below {high} {_range(low, high)}"
    return None


def _range(low: int | None, high: int | None) -> str:
    """A field's rule, as a check's reason says it."""
    return f"(its range is [low, high) = [{'-inf' if low is None else low}, " \
           f"{'inf' if high is None else high}))"


def same(a: Payload, b: Payload) -> bool:
    """Whether two payloads hold the same names and the same values, bit for bit."""
    if a.keys() != b.keys():
        return False
    for name, x in a.items():
        y = b[name]
        if type(x) is not type(y):
            return False
        if isinstance(x, np.ndarray):
            if x.dtype != y.dtype or x.shape != y.shape or x.tobytes() != y.tobytes():
                return False
        elif x != y:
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
