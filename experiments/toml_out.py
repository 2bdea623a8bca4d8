"""A small TOML writer for configuration documents (tables of scalars and arrays)."""

from __future__ import annotations

import json
from typing import Any


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def to_toml(document: dict[str, Any]) -> str:
    """Write a mapping as TOML; ``None`` values become comments (TOML has no null)."""
    lines: list[str] = []
    tables = {k: v for k, v in document.items() if isinstance(v, dict)}
    for key, value in document.items():
        if key in tables:
            continue
        lines.append(f"# {key} = (unset)" if value is None else f"{key} = {_value(value)}")
    for name, table in tables.items():
        lines.append("")
        lines.append(f"[{name}]")
        for key, value in table.items():
            lines.append(f"# {key} = (unset)" if value is None else f"{key} = {_value(value)}")
    return "\n".join(lines) + "\n"
