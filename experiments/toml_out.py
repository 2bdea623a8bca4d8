"""A small TOML writer for configuration documents: nested tables, arrays, arrays of
tables; ``None`` becomes a comment (TOML has no null)."""

from __future__ import annotations

import json
import re
from typing import Any

_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def _key(k: str) -> str:
    return k if _BARE.match(k) else json.dumps(k)


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()
                               if x is not None) + "}"
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def _is_tables(v: Any) -> bool:
    return isinstance(v, list | tuple) and bool(v) and all(isinstance(x, dict) for x in v)


def _write(lines: list[str], path: list[str], table: dict[str, Any], header: str,
           notes: dict[str, str]) -> None:
    plain = {k: v for k, v in table.items()
             if not (isinstance(v, dict) and v) and not _is_tables(v)}
    if header:
        lines += ["", header]
    for k, v in plain.items():
        note = notes.get(".".join([*path, k]))
        if note:
            lines.append(f"# {note}")
        lines.append(f"# {k} = (unset)" if v is None else f"{_key(k)} = {_value(v)}")
    for k, v in table.items():
        name = ".".join(_key(p) for p in [*path, k])
        if isinstance(v, dict) and v:
            _write(lines, [*path, k], v, f"[{name}]", notes)
        elif _is_tables(v):
            for item in v:
                _write(lines, [*path, k], item, f"[[{name}]]", notes)


def to_toml(document: dict[str, Any], notes: dict[str, str] | None = None) -> str:
    """Write a mapping as TOML; ``notes`` (dotted key → text) become a comment line above
    their keys."""
    lines: list[str] = []
    _write(lines, [], document, "", notes or {})
    return "\n".join(lines).lstrip("\n") + "\n"
