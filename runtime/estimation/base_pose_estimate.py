"""What the base estimator reports: the torso pose at one sample, and its counters."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from runtime.angles import yaw_of


@dataclass(frozen=True)
class BasePoseEstimate:
    """The estimated torso pose at one sample.

    Attributes:
        position: Torso (base link) origin [3] [m], world.
        rotation: Torso orientation [3, 3], world.
        velocity: Inertial unit velocity [3] [m/s], world.
        covariance: [6, 6] over (position [m], world-frame rotation vector [rad]).
        contacts: Feet used as landmarks at this sample.
        gyro_bias: Estimated gyro bias [3] [rad/s], IMU frame.
        reseated: Why this sample re-seated the filter after a gap ('' if it did not).
    """

    position: np.ndarray
    rotation: np.ndarray
    velocity: np.ndarray
    covariance: np.ndarray
    contacts: tuple[str, ...]
    gyro_bias: np.ndarray
    reseated: str = ""

    @property
    def yaw(self) -> float:
        """Heading of the torso's x axis [rad]."""
        return yaw_of(self.rotation)


@dataclass
class EstimatorStats:
    """Counters of the filter's decisions."""

    updates: int = 0
    touchdowns: int = 0
    measurements: int = 0
    refused: int = 0
    reanchored: int = 0
    tilt_updates: int = 0
    gaps: int = 0  # updates over more than max_update_dt_s, re-seated on a standing foot
    gaps_refused: int = 0  # such updates with no foot to re-seat on (EstimatorGapError)
    longest_gap_s: float = 0.0  # [s]
    refused_in_row: dict[str, int] = field(default_factory=lambda: {"left": 0, "right": 0})
