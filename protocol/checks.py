"""Checks of one input value: its type, finiteness and range, failing with a one-line error.

One mechanism for every contract the project reads: configuration files
(``runtime.config``), wire fields (``protocol.fields``), scenario files
(``protocol.scenario``) and plan documents (``protocol.plan_json``). Each check
raises the caller's error class (an ``InputError``) naming the offending field,
so a command line tool can print it as one line and exit 2.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from protocol.errors import InputError


def type_name(value: Any) -> str:
    """Type name of ``value`` for error messages."""
    return type(value).__name__


def finite_number(value: Any, field: str, *, error: type[InputError] = InputError,
                  source: str = "") -> float:
    """``value`` as a finite float; an int or numpy number counts, a bool does not.

    Raises:
        error: "must be a number" or "must be finite", naming ``field``.
    """
    if type(value) is float:  # the common case, first
        number = value
    elif isinstance(value, bool) or not isinstance(value, float | int | np.floating |
                                                   np.integer):
        raise error(f"must be a number, got {type_name(value)}", field=field, source=source)
    else:
        try:
            number = float(value)
        except OverflowError:
            raise error("number out of float range", field=field, source=source) from None
    if not math.isfinite(number):
        raise error(f"must be finite, got {number}", field=field, source=source)
    return number


def in_range(value: float, field: str, *, gt: float | None = None, ge: float | None = None,
             lt: float | None = None, le: float | None = None, unit: str = "",
             error: type[InputError] = InputError, source: str = "") -> None:
    """Check ``value`` against its bounds (each None: no bound); ``unit`` goes into the message.

    Raises:
        error: "must be > 0.0 m, got -1.0 m", naming ``field``.
    """
    for bound, ok, symbol in ((gt, gt is not None and value > gt, ">"),
                              (ge, ge is not None and value >= ge, ">="),
                              (lt, lt is not None and value < lt, "<"),
                              (le, le is not None and value <= le, "<=")):
        if bound is not None and not ok:
            suffix = f" {unit}" if unit else ""
            raise error(f"must be {symbol} {bound}{suffix}, got {value}{suffix}", field=field,
                        source=source)


def one_of(value: Any, choices: tuple[Any, ...], field: str, *,
           error: type[InputError] = InputError, source: str = "") -> None:
    """Check that ``value`` is one of ``choices``.

    Raises:
        error: "must be one of [...]", naming ``field``.
    """
    if value not in choices:
        raise error(f"must be one of {list(choices)}, got {value!r}", field=field,
                    source=source)


__all__ = ["finite_number", "in_range", "one_of", "type_name"]
