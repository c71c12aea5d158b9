"""A scenario document written as a DESIGN 4.2 TOML file.

The writer is small because a scenario document is: top-level values, tables
of values and arrays of tables, each value a bool, number, string or a list of
them. Numbers are written as the shortest text that reads back as the same
float, so ``tomllib.loads`` gives the document back exactly.
"""

from __future__ import annotations

import math
from typing import Any


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        number = float(value)
        if not math.isfinite(number):
            raise ValueError(f"not a finite number: {value}")
        return repr(number)  # shortest text that reads back as the same float
    if isinstance(value, str):
        # a TOML basic string; JSON's escapes are TOML's for these characters
        escaped = value.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")
        return f'"{escaped}"'
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} as a TOML value")


def scenario_toml(document: dict[str, Any], comments: tuple[str, ...] = ()) -> str:
    """The document as a DESIGN 4.2 TOML file (``tomllib.loads`` gives it back exactly)."""
    lines = [f"# {c}" for c in comments]
    tables = [key for key, value in document.items() if isinstance(value, dict)]
    arrays = [key for key, value in document.items()
              if isinstance(value, list) and value and isinstance(value[0], dict)]
    for key, value in document.items():
        if key not in tables and key not in arrays:
            lines.append(f"{key} = {_toml_value(value)}")
    for key in tables:
        lines += ["", f"[{key}]"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in document[key].items()]
    for key in arrays:
        for table in document[key]:
            lines += ["", f"[[{key}]]"]
            lines += [f"{k} = {_toml_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


__all__ = ["scenario_toml"]
