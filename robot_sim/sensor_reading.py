"""What NAO's drivers report at one instant: encoders, IMU, foot force sensors.

No ground truth here: this record is all a controller on the simulated robot
ever sees of it (error models: :mod:`robot_sim.sensors`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SensorReading:
    """What NAO's drivers report at one instant (no ground truth here).

    Attributes:
        t: Simulated time [s] since spawn.
        q: Joint encoder angles [rad], ``model.JOINT_NAMES`` order (12-bit steps).
        dq: Joint velocities [rad/s]: successive encoder readings over the period.
        imu_quaternion: Torso orientation in the world (x, y, z, w), as NAO's
            inertial unit estimates it: filtered roll and pitch (gravity-aligned,
            small noise); a yaw integrated from the biased gyro since the robot was
            handed over (starts at the true heading, then drifts: not to be trusted).
        gyro: Angular velocity in the IMU frame [rad/s] (bias and noise).
        accelerometer: Specific force in the IMU frame [m/s^2] (+9.81 on z at rest).
        fsr_left: Four FSR forces of the left foot [N] (FL, FR, RL, RR): gain error,
            noise, 0-25 N each.
        fsr_right: Same for the right foot.
        (Error model and sources: :mod:`robot_sim.sensors`.)
        fallen: Whether the simulator has declared a fall.
    """

    t: float
    q: np.ndarray
    dq: np.ndarray
    imu_quaternion: np.ndarray
    gyro: np.ndarray
    accelerometer: np.ndarray
    fsr_left: np.ndarray
    fsr_right: np.ndarray
    fallen: bool = False

    @property
    def foot_force(self) -> dict[str, float]:
        """Total normal force per foot [N] (sum of its FSRs)."""
        return {"left": float(self.fsr_left.sum()), "right": float(self.fsr_right.sum())}


__all__ = ["SensorReading"]
