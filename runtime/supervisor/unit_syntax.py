"""The unit-file syntax: lines into ``Key=Value`` assignments, and systemd's value types.

systemd.syntax(7): ``[Section]`` headers, ``Key=Value`` lines, ``#`` and ``;``
comments, a trailing backslash continues a line; time spans, signals and
booleans as systemd.time(7) and systemd.unit(5) write them. Pure: text in,
values out; :mod:`runtime.supervisor.units` interprets the assignments.
"""

from __future__ import annotations

import math
import re
import signal
from dataclasses import dataclass

from protocol.errors import InputError

_TIME_UNITS = {
    "us": 1e-6, "usec": 1e-6, "µs": 1e-6, "ms": 1e-3, "msec": 1e-3,
    "": 1.0, "s": 1.0, "sec": 1.0, "second": 1.0, "seconds": 1.0,
    "m": 60.0, "min": 60.0, "minute": 60.0, "minutes": 60.0,
    "h": 3600.0, "hr": 3600.0, "hour": 3600.0, "hours": 3600.0,
    "d": 86400.0, "day": 86400.0, "days": 86400.0,
    "w": 604800.0, "week": 604800.0, "weeks": 604800.0,
}
_TIME_TERM = re.compile(r"\s*(\d+(?:\.\d*)?|\.\d+)\s*([a-zµ]*)")


class UnitError(InputError):
    """A unit file the supervisor cannot use; names the file (and line) and the key."""


@dataclass(frozen=True)
class Assignment:
    """One ``Key=Value`` line of a unit file or drop-in."""

    section: str
    key: str
    value: str
    source: str  # "file:line"




def parse_timespan(text: str) -> float:
    """A systemd time span ("5s", "1min 30s", "500ms", "infinity") in seconds."""
    value = text.strip()
    if value == "infinity":
        return math.inf
    if not value:
        raise ValueError("empty time span")
    total, pos = 0.0, 0
    while pos < len(value):
        match = _TIME_TERM.match(value, pos)
        if match is None or match.group(2) not in _TIME_UNITS:
            raise ValueError(f"not a time span: {text!r} (e.g. 5s, 500ms, 1min 30s, infinity)")
        total += float(match.group(1)) * _TIME_UNITS[match.group(2)]
        pos = match.end()
        while pos < len(value) and value[pos].isspace():
            pos += 1
    return total


def parse_signal(text: str) -> int:
    """``SIGTERM``, ``TERM`` or a number, as a signal number."""
    value = text.strip()
    if value.isdigit():
        return int(signal.Signals(int(value)))
    name = value if value.startswith("SIG") else "SIG" + value
    try:
        return int(signal.Signals[name])
    except KeyError:
        raise ValueError(f"not a signal: {text!r}") from None


def parse_boolean(text: str) -> bool:
    """A systemd boolean: 1/yes/true/on or 0/no/false/off."""
    value = text.strip().lower()
    if value in ("1", "yes", "y", "true", "t", "on"):
        return True
    if value in ("0", "no", "n", "false", "f", "off"):
        return False
    raise ValueError(f"not a boolean: {text!r}")


def parse_unit_text(text: str, source: str) -> list[Assignment]:
    """The assignments of one unit file or drop-in, in file order."""
    assignments: list[Assignment] = []
    section = ""
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        number = i + 1
        line = lines[i].strip()
        i += 1
        if not line or line[0] in "#;":
            continue
        if line.startswith("["):
            if not line.endswith("]") or len(line) < 3:
                raise UnitError(f"bad section header {line!r}", source=f"{source}:{number}")
            section = line[1:-1]
            continue
        # A trailing backslash joins the next line (comment lines in between are skipped).
        while line.endswith("\\"):
            line = line[:-1] + " "
            while i < len(lines) and lines[i].lstrip()[:1] in ("#", ";"):
                i += 1
            if i >= len(lines):
                break
            line += lines[i].strip()
            i += 1
        key, sep, value = line.partition("=")
        if not sep or not key.strip():
            raise UnitError(f"expected Key=Value, got {line!r}", source=f"{source}:{number}")
        if not section:
            raise UnitError("assignment outside of a section", source=f"{source}:{number}")
        assignments.append(Assignment(section, key.strip(), value.strip(), f"{source}:{number}"))
    return assignments
