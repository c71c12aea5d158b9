"""NAO's sensors as its drivers report them: the simulator's truth through their errors.

Every number below is a :class:`SensorParams` field; the sources:

* Inertial unit (``shared/reference/nao-sensors.md``: Aldebaran, "Inertial unit", NAO V5).
  The board gives roll and pitch from its gyro/accelerometer fusion (gravity is their
  absolute reference) and its yaw only by integrating the gyro: yaw drifts.

  - gyro noise density 0.03 deg/s/sqrt(Hz): B-Human's NAO inertial filter
    (bhuman/BHumanCodeRelease, ``InertialDataProvider``: "gyroDeviation ... Noise of the
    gyro in deg/s / sqrt(Hz)"), i.e. 0.3 deg/s per 100 Hz sample;
  - gyro bias: a still NAO whose gyro averages more than 1 deg/s is declared to have an
    offset and recalibrated (B-Human's ``GyroOffsetProvider``, ``thresholdZero = 1_deg``),
    so working offsets are below that: drawn per axis with sigma 0.2 deg/s (1 deg/s is
    5 sigma). The yaw integrated from it drifts by bias * t (sigma 12 deg/min) plus a
    random walk of 0.03 deg/sqrt(s);
  - gyro range +-500 deg/s, accelerometer range +-2 g (Aldebaran);
  - accelerometer noise 0.1 m/s^2 (1 % of g: the 1 % precision Aldebaran gives for the
    V3/V4 accelerometer; none is published for V5);
  - roll and pitch error 0.2 deg: no figure is published; it is what the 1 % accelerometer
    error, averaged by the board's filter over ~10 samples, leaves of a tilt (0.57 deg
    raw / sqrt(10)). A fusion filter's error is low-pass, not white: from one 10 ms sample
    to the next its angle changes by the gyro's noise times 10 ms (0.003 deg), while the
    accelerometer's error leaks in over the filter's time constant. So the error is a
    first-order Gauss-Markov process of that sigma and a 1 s time constant (a typical
    complementary filter crossover; Aldebaran gives none).

* Foot force sensors (Aldebaran "FSRs": 0 to 25 N each; ALFSR: the absolute total is
  not meaningful). Interlink FSR 400-series data (force repeatability +-2 % single part,
  +-6 % part to part) give a fixed per-sensor gain error (sigma 6 %), a 2 % noise on the
  reading plus a 0.05 N floor, and the 25 N saturation.

* Joint encoders: magnetic rotary encoders, 12 bits per turn (2 pi / 4096 = 0.088 deg).
  NAO reports angles only; the velocities are the driver's difference of successive
  readings over the control period.

All draws come from one generator seeded with ``SensorParams.seed``: a run is
reproducible, another seed is another robot. Pure: truth in, readings out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from runtime.angles import wrap_angle
from runtime.config import param

DEG = math.pi / 180.0
GRAVITY = 9.81  # [m/s^2]


@dataclass
class SensorParams:
    """Error model of NAO's inertial unit, foot force sensors and joint encoders."""

    seed: int = param(0, ge=0, doc="seed of every sensor error (bias draws and noise)")
    imu_angle_noise_deg: float = param(
        0.2, unit="deg", ge=0.0, doc="sigma of the inertial unit's roll and pitch error")
    imu_angle_noise_time_s: float = param(
        1.0, unit="s", gt=0.0,
        doc="correlation time of that error (the fusion filter's time constant)")
    gyro_noise_density_dps: float = param(
        0.03, unit="deg/s/sqrt(Hz)", ge=0.0,
        doc="gyro white noise density (B-Human's NAO filter); per sample x sqrt(rate)")
    gyro_bias_sigma_dps: float = param(
        0.2, unit="deg/s", ge=0.0,
        doc="sigma of the constant gyro bias drawn per axis (still NAOs above 1 deg/s "
            "are recalibrated); the integrated yaw drifts with it")
    gyro_range_dps: float = param(500.0, unit="deg/s", gt=0.0, doc="gyro saturation")
    accel_noise: float = param(0.1, unit="m/s^2", ge=0.0, doc="accelerometer white noise")
    accel_range_g: float = param(2.0, unit="g", gt=0.0, doc="accelerometer saturation")
    fsr_gain_sigma: float = param(0.06, ge=0.0, lt=0.5,
                                  doc="per-sensor gain error (FSR part-to-part 6 %)")
    fsr_noise_fraction: float = param(0.02, ge=0.0, doc="FSR noise as a fraction of the force")
    fsr_noise_floor: float = param(0.05, unit="N", ge=0.0, doc="FSR noise at no load")
    fsr_range: float = param(25.0, unit="N", gt=0.0, doc="FSR saturation (NAO: 0-25 N)")
    encoder_bits: int = param(12, ge=0, le=24,
                              doc="joint encoder resolution, bits per turn; 0 = exact")

    @classmethod
    def exact(cls) -> SensorParams:
        """Error-free sensors (the simulator's truth), for comparisons and physics tests."""
        return cls(imu_angle_noise_deg=0.0, gyro_noise_density_dps=0.0,
                   gyro_bias_sigma_dps=0.0, accel_noise=0.0, fsr_gain_sigma=0.0,
                   fsr_noise_fraction=0.0, fsr_noise_floor=0.0, encoder_bits=0)


def rpy_of(rotation: np.ndarray) -> tuple[float, float, float]:
    """Roll, pitch, yaw [rad] of a rotation matrix (R = Rz(yaw) Ry(pitch) Rx(roll))."""
    pitch = math.asin(float(np.clip(-rotation[2, 0], -1.0, 1.0)))
    roll = math.atan2(float(rotation[2, 1]), float(rotation[2, 2]))
    yaw = math.atan2(float(rotation[1, 0]), float(rotation[0, 0]))
    return roll, pitch, yaw


def quaternion_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Unit quaternion (x, y, z, w) of R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return np.array([sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy])


@dataclass(frozen=True)
class ImuReading:
    """What the inertial unit reports."""

    quaternion: np.ndarray  # (x, y, z, w): filtered roll, pitch; gyro-integrated yaw
    gyro: np.ndarray  # [rad/s] in the IMU frame
    accelerometer: np.ndarray  # [m/s^2] specific force in the IMU frame


class SensorModel:
    """NAO's sensor errors over one run (the biases are drawn once, at construction)."""

    def __init__(self, params: SensorParams, n_joints: int, sample_period: float) -> None:
        """Draw the run's constant errors.

        Args:
            params: The error model.
            n_joints: Number of joint encoders.
            sample_period: Driver sample period [s] (NAO's DCM: 10 ms).
        """
        if sample_period <= 0.0:
            raise ValueError(f"sample_period must be > 0, got {sample_period}")
        self.params = params
        self.period = sample_period
        self.rng = np.random.default_rng(params.seed)
        self.gyro_bias = self.rng.normal(0.0, params.gyro_bias_sigma_dps * DEG, 3)  # [rad/s]
        self.fsr_gain = {side: 1.0 + self.rng.normal(0.0, params.fsr_gain_sigma, 4)
                         for side in ("left", "right")}
        self.gyro_sigma = params.gyro_noise_density_dps * DEG / math.sqrt(sample_period)
        self.encoder_step = (2.0 * math.pi / 2 ** params.encoder_bits
                             if params.encoder_bits > 0 else 0.0)  # [rad]
        self.yaw_error = 0.0  # [rad] integrated gyro error about world z
        self._angle_keep = math.exp(-sample_period / params.imu_angle_noise_time_s)
        self.angle_error = self.rng.normal(0.0, params.imu_angle_noise_deg * DEG, 2)  # [rad]
        self._last_true_yaw: float | None = None

    def imu(self, rotation: np.ndarray, angular_velocity: np.ndarray,
            specific_force: np.ndarray) -> ImuReading:
        """One inertial sample from the true IMU rotation (world), rate and specific force.

        Args:
            rotation: True IMU orientation in the world (3x3).
            angular_velocity: True angular velocity in the IMU frame [rad/s].
            specific_force: True specific force in the IMU frame [m/s^2].
        """
        p = self.params
        gyro = (np.asarray(angular_velocity, dtype=np.float64) + self.gyro_bias
                + self.rng.normal(0.0, self.gyro_sigma, 3))
        limit = p.gyro_range_dps * DEG
        gyro = np.clip(gyro, -limit, limit)
        roll, pitch, yaw = rpy_of(rotation)
        # yaw: the integral of the gyro's world-z rate. Its true part is the true yaw change
        # (taken exactly: the board integrates at its own rate); its error part is the
        # gyro's error (bias and noise) on world z over one sample.
        error_world_z = float(rotation[2] @ (gyro - np.asarray(angular_velocity)))
        if self._last_true_yaw is not None:
            self.yaw_error += error_world_z * self.period
        self._last_true_yaw = yaw
        # roll, pitch: Gauss-Markov error of stationary sigma imu_angle_noise_deg
        keep = self._angle_keep
        self.angle_error = (keep * self.angle_error + math.sqrt(1.0 - keep * keep)
                            * self.rng.normal(0.0, p.imu_angle_noise_deg * DEG, 2))
        quat = quaternion_rpy(roll + self.angle_error[0], pitch + self.angle_error[1],
                              wrap_angle(yaw + self.yaw_error))
        accel = (np.asarray(specific_force, dtype=np.float64)
                 + self.rng.normal(0.0, p.accel_noise, 3))
        a_limit = p.accel_range_g * GRAVITY
        return ImuReading(quaternion=quat, gyro=gyro,
                          accelerometer=np.clip(accel, -a_limit, a_limit))

    def fsr(self, side: str, forces: np.ndarray) -> np.ndarray:
        """Four FSR readings [N] of one foot from the true forces on them."""
        p = self.params
        true = np.asarray(forces, dtype=np.float64)
        sigma = p.fsr_noise_floor + p.fsr_noise_fraction * np.abs(true)
        reading = self.fsr_gain[side] * true + self.rng.normal(0.0, 1.0, 4) * sigma
        return np.clip(reading, 0.0, p.fsr_range)

    def encoders(self, q: np.ndarray) -> np.ndarray:
        """Joint angles [rad] as the 12-bit encoders count them (nearest step)."""
        q = np.asarray(q, dtype=np.float64)
        if self.encoder_step == 0.0:
            return q.copy()
        return np.round(q / self.encoder_step) * self.encoder_step
