"""The map's variances grown with the robot's pose uncertainty (elevation_mapping's motion update).

elevation_mapping's ``RobotMotionMapUpdater`` adds, at each map update, how much
the robot pose's covariance grew since the previous update to every cell: the
height variance by the growth along z, the horizontal variances by the growth in
x, y and their correlation. Cells seen long ago become less certain relative to
the robot as its odometry drifts, so the fusion's Mahalanobis gate lets fresh
measurements replace them. :class:`MotionUncertainty` turns the stream of pose
covariances into those increments; ``ElevationMapper.add_motion_uncertainty``
applies them.

Pure: numpy in, numpy out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class VarianceIncrement:
    """What one update adds to every cell.

    Attributes:
        height: Height variance [m^2].
        horizontal_x: Horizontal variance along x [m^2].
        horizontal_y: Horizontal variance along y [m^2].
        horizontal_xy: Horizontal covariance x-y [m^2].
    """

    height: float
    horizontal_x: float
    horizontal_y: float
    horizontal_xy: float

    @property
    def is_zero(self) -> bool:
        """Nothing to add."""
        return self.height == 0.0 and self.horizontal_x == 0.0 and self.horizontal_y == 0.0


class MotionUncertainty:
    """Covariance growth of the robot's position between consecutive map updates."""

    def __init__(self) -> None:
        self._last: np.ndarray | None = None

    def increment(self, pose_covariance: np.ndarray) -> VarianceIncrement:
        """The growth since the previous call of the position block of ``pose_covariance``.

        ``pose_covariance`` is [6, 6] over (x, y, z [m], rotation [rad]) in the
        world frame (``protocol.BasePose``). The first call only remembers it. A
        shrinking covariance (a filter that became surer) adds nothing: the part
        of the change that is not positive semidefinite is dropped, as the map's
        variances never shrink by motion.
        """
        cov = np.asarray(pose_covariance, dtype=np.float64)
        if cov.shape != (6, 6) or not np.all(np.isfinite(cov)):
            raise ValueError(f"pose_covariance: need a finite 6x6 matrix, got {cov.shape}")
        position = 0.5 * (cov[:3, :3] + cov[:3, :3].T)
        last, self._last = self._last, position
        if last is None:
            return VarianceIncrement(0.0, 0.0, 0.0, 0.0)
        values, vectors = np.linalg.eigh(position - last)
        grown = (vectors * np.maximum(values, 0.0)) @ vectors.T
        return VarianceIncrement(float(grown[2, 2]), float(grown[0, 0]), float(grown[1, 1]),
                                 float(grown[0, 1]))


__all__ = ["MotionUncertainty", "VarianceIncrement"]
