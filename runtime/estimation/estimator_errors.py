"""Sensor readings and updates the base estimator refuses, with what is wrong with them."""

from __future__ import annotations

import numpy as np


class EstimatorInputError(ValueError):
    """A sensor reading the estimator cannot use; the filter is left unchanged.

    Attributes:
        field: The reading at fault (e.g. ``"gyro"``).
        reason: What is wrong with it.
    """

    def __init__(self, field: str, reason: str) -> None:
        super().__init__(f"{field}: {reason}")
        self.field = field
        self.reason = reason


class EstimatorGapError(EstimatorInputError):
    """An update spanning a gap with no foot that stood through it; the filter is unchanged.

    Attributes:
        gap_s: The update's span [s].
        limit_s: ``max_update_dt_s`` [s].
    """

    def __init__(self, gap_s: float, limit_s: float, reason: str) -> None:
        super().__init__("dt", f"{gap_s:.3f} s exceeds max_update_dt_s = {limit_s:g} s and "
                               f"{reason}: start() the estimator again")
        self.gap_s = gap_s
        self.limit_s = limit_s


def finite_reading(name: str, value: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """``value`` as a float array of ``shape``, all finite, or :class:`EstimatorInputError`."""
    array = np.asarray(value, dtype=np.float64)
    if array.shape != shape:
        raise EstimatorInputError(name, f"shape {array.shape}, expected {shape}")
    if not np.all(np.isfinite(array)):
        raise EstimatorInputError(name, "not finite")
    return array
