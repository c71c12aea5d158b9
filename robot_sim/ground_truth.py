"""The simulator's ground truth: link poses, the centre of mass, the torso's tilt, falls.

FOR TESTS, THE REFEREE (:mod:`robot_sim.judge`) AND THE FALL CHECK ONLY: no
controller may read it; what a controller gets is a
:class:`robot_sim.sensor_reading.SensorReading`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from runtime.angles import yaw_of


@dataclass(frozen=True)
class Pose:
    """A rigid pose in the world: position [m] and rotation matrix."""

    position: np.ndarray
    rotation: np.ndarray

    @property
    def yaw(self) -> float:
        """Heading of the x axis about world z [rad]."""
        return yaw_of(self.rotation)

    def xyz_yaw(self) -> np.ndarray:
        """(x, y, z, yaw) as footsteps are written."""
        return np.array([*self.position, self.yaw])


@dataclass(frozen=True)
class GroundTruth:
    """Simulator ground truth, FOR TESTS AND THE FALL JUDGE ONLY (not a sensor)."""

    t: float
    torso: Pose
    soles: dict[str, Pose]
    camera: Pose  # Xtion optical frame (z along the view, x right, y down)
    com: np.ndarray  # [m] whole-body centre of mass
    torso_tilt_deg: float  # angle between the torso z axis and world z
    torso_height: float  # [m] torso origin above the ground below it


@dataclass(frozen=True)
class FallEvent:
    """The moment the simulator declared a fall."""

    t: float
    reason: str
    torso_tilt_deg: float
    torso_height: float


__all__ = ["FallEvent", "GroundTruth", "Pose"]
