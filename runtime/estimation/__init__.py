"""On-board state estimation: the base pose from NAO's own sensors (encoders, IMU, FSRs).

:class:`BaseEstimator` is a contact-aided invariant EKF (Hartley et al. 2020)
on the IMU and the legs' forward kinematics (:class:`LegKinematics`); pure,
numpy in and out. The gait daemon runs it on every RobotState and publishes
its estimate (``protocol.BasePose``).
"""

from runtime.estimation.invariant_ekf import (
    BaseEstimator,
    BasePoseEstimate,
    EstimatorInputError,
    EstimatorParams,
    EstimatorStats,
)
from runtime.estimation.leg_kinematics import LegKinematics, SoleInImu

__all__ = [
    "BaseEstimator",
    "BasePoseEstimate",
    "EstimatorInputError",
    "EstimatorParams",
    "EstimatorStats",
    "LegKinematics",
    "SoleInImu",
]
