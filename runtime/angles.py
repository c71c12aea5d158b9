"""Angles: the one wrapping rule (compiled: the planning kernels inline it)."""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True, nogil=True)
def wrap_angle(angle: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return angle - 2.0 * math.pi * math.floor((angle + math.pi) / (2.0 * math.pi))
