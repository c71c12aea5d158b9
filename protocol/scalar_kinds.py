"""Scalar field kinds of the wire schema: numbers, booleans, strings, enum choices.

A kind turns a Python value into its msgpack form (``to_wire``) and back
(``from_wire``), checking type and range both ways; every failure is a
:class:`~protocol.errors.ProtocolError` naming the offending field. Arrays are
``protocol.array_kind``'s, containers and the schema ``protocol.fields``'.
"""

from __future__ import annotations

import enum
import math
from typing import Any

import numpy as np

from protocol.checks import finite_number, in_range, type_name
from protocol.errors import ProtocolError

INT64_MIN = -(2**63)
INT64_MAX = 2**63 - 1
UINT64_MAX = 2**64 - 1
UINT32_MAX = 2**32 - 1

MAX_STR_LEN = 256  # [characters] default cap of a string field


class Kind:
    """How one field is validated and converted (base class)."""

    def to_wire(self, value: Any, where: str, /) -> Any:
        """Validate a Python value and return its msgpack form."""
        raise NotImplementedError

    def from_wire(self, raw: Any, where: str, /) -> Any:
        """Validate a msgpack value and return its Python form."""
        raise NotImplementedError

    def describe(self) -> str:
        """One-line wire description for SPEC.md."""
        raise NotImplementedError


class Float(Kind):
    """A finite float64 scalar with optional bounds (ints on the wire are accepted)."""

    def __init__(self, *, ge: float | None = None, gt: float | None = None,
                 le: float | None = None, lt: float | None = None) -> None:
        self.ge, self.gt, self.le, self.lt = ge, gt, le, lt
        self.bounded = any(bound is not None for bound in (ge, gt, le, lt))

    def _check(self, value: Any, where: str) -> float:
        if type(value) is float and math.isfinite(value):  # the common case, inline
            number = value
        else:
            number = finite_number(value, where, error=ProtocolError)
        if self.bounded:
            in_range(number, where, gt=self.gt, ge=self.ge, lt=self.lt, le=self.le,
                     error=ProtocolError)
        return number

    to_wire = _check
    from_wire = _check

    def describe(self) -> str:
        """One-line wire description."""
        bounds = [f"{op} {v}" for op, v in ((">=", self.ge), (">", self.gt),
                                            ("<=", self.le), ("<", self.lt)) if v is not None]
        return "float64" + (f" ({', '.join(bounds)})" if bounds else "")


class Int(Kind):
    """An integer scalar within [ge, le] (bools refused)."""

    def __init__(self, *, ge: int = INT64_MIN, le: int = INT64_MAX) -> None:
        self.ge, self.le = ge, le

    def _check(self, value: Any, where: str) -> int:
        if type(value) is int:
            if self.ge <= value <= self.le:
                return value
        elif isinstance(value, bool) or not isinstance(value, int | np.integer):
            raise ProtocolError(f"must be an integer, got {type_name(value)}", field=where)
        number = int(value)
        if not self.ge <= number <= self.le:
            raise ProtocolError(f"must be in [{self.ge}, {self.le}], got {number}", field=where)
        return number

    to_wire = _check
    from_wire = _check

    def describe(self) -> str:
        """One-line wire description."""
        return f"int in [{self.ge}, {self.le}]"


class Bool(Kind):
    """A msgpack boolean (ints refused)."""

    def _check(self, value: Any, where: str) -> bool:
        if not isinstance(value, bool | np.bool_):
            raise ProtocolError(f"must be a boolean, got {type_name(value)}", field=where)
        return bool(value)

    to_wire = _check
    from_wire = _check

    def describe(self) -> str:
        """One-line wire description."""
        return "bool"


class Str(Kind):
    """A UTF-8 string of at most ``max_len`` code points, optionally non-empty or a key chunk.

    Lengths count Unicode code points (Python's ``len``): not bytes, not UTF-16
    units, not grapheme clusters ("é" written as one code point is 1, as "e" plus
    a combining accent 2).
    """

    def __init__(self, *, max_len: int = MAX_STR_LEN, non_empty: bool = False,
                 key_chunk: bool = False) -> None:
        self.max_len, self.non_empty, self.key_chunk = max_len, non_empty, key_chunk

    def _check(self, value: Any, where: str) -> str:
        if not isinstance(value, str):
            raise ProtocolError(f"must be a string, got {type_name(value)}", field=where)
        if len(value) > self.max_len:
            raise ProtocolError(f"longer than {self.max_len} code points ({len(value)})",
                                field=where)
        if self.non_empty and not value:
            raise ProtocolError("must not be empty", field=where)
        if self.key_chunk and value and not is_key_chunk(value):
            raise ProtocolError(f"must match [A-Za-z0-9_.-]+, got {value!r}", field=where)
        return value

    to_wire = _check
    from_wire = _check

    def describe(self) -> str:
        """One-line wire description."""
        extra = ", non-empty" if self.non_empty else ""
        extra += ", [A-Za-z0-9_.-]" if self.key_chunk else ""
        return f"str (<= {self.max_len} code points{extra})"


_KEY_CHARS = frozenset("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_.-")


def is_key_chunk(text: str) -> bool:
    """Whether ``text`` may stand as one chunk of a Zenoh key expression."""
    return bool(text) and all(c in _KEY_CHARS for c in text)


class Choice(Kind):
    """A string enum: the member's value on the wire."""

    def __init__(self, cls: type[enum.Enum]) -> None:
        self.cls = cls
        self.by_value = {member.value: member for member in cls}

    def to_wire(self, value: Any, where: str) -> str:
        """Accept a member or its string value."""
        if isinstance(value, self.cls):
            return str(value.value)
        if isinstance(value, str) and value in self.by_value:
            return value
        return self._refuse(value, where)

    def from_wire(self, raw: Any, where: str) -> enum.Enum:
        """Return the member named by ``raw``."""
        if isinstance(raw, str):
            member = self.by_value.get(raw)
            if member is not None:
                return member
        return self._refuse(raw, where)

    def _refuse(self, value: Any, where: str) -> Any:
        shown = repr(value)[:40] if isinstance(value, str) else type_name(value)
        raise ProtocolError(f"must be one of {sorted(self.by_value)}, got {shown}", field=where)

    def describe(self) -> str:
        """One-line wire description."""
        return "str, one of " + " | ".join(f'"{v}"' for v in self.by_value)
