"""On-board base pose: a contact-aided invariant EKF on the IMU and leg kinematics.

The filter of Hartley et al. 2020 ("Contact-aided invariant extended Kalman
filtering for robot state estimation", IJRR), the leg-inertial odometry of
Bloesch et al. 2013 (the thesis' [41]) in its invariant form, with flat feet:
each foot in contact is a landmark with a full pose (position and
orientation, as DILIGENT-KIO, Ramadoss et al. 2021, does for humanoids), so
that the heading is carried from foot to foot and the gyro's yaw bias is
observable while a foot stands. Fed only by what NAO's drivers report
(:class:`protocol.RobotState`):

* gyro and accelerometer (IMU frame) -> the prediction: orientation, velocity
  and position of the inertial unit, integrated at the sensor rate, with the
  gyro bias in the state;
* joint encoders -> forward kinematics of each sole in the IMU frame
  (:mod:`runtime.estimation.leg_kinematics`): the measurement of every foot in
  contact, with the encoders' quantisation carried through the leg Jacobian;
* FSRs -> which feet are in contact. A foot that lands enters the state where
  the kinematics put it (its covariance from the base's, as Hartley's
  augmentation); a foot that lifts leaves the measurement;
* the inertial unit's own roll and pitch (its yaw drifts: never used) -> a
  slow, loosely weighted measurement of the gravity direction.

State X = (R, v, p, d_L, d_R) in SE_4(3), the foot orientations Z_L, Z_R in
SO(3), and the gyro bias b_g. Error (right-invariant, "left" perturbation)
xi: R = Exp(xi_R) R_hat, x = Exp(xi_R) x_hat + J_l(xi_R) xi_x for x in v, p,
d, Z = Exp(xi_Z) Z_hat, b_g = b_hat + xi_b; order of xi:
R, v, p, b_g, d_L, Z_L, d_R, Z_R (24). With it the prediction's error
dynamics do not depend on the estimate (bias terms aside) and the foot
position measurement has no orientation term: the unobservable yaw and
position are not made observable by linearisation, which keeps the
covariance consistent over long walks.

Output, every update: the torso (base link) pose, its 6x6 covariance over
(position [m] in world axes, rotation [rad] as a world-frame rotation
vector, ROS's PoseWithCovariance order), the velocity and the contacts.

Gaps: an update spanning more than ``max_update_dt_s`` (the caller's loop
stalled for seconds and skipped the states between) is not integrated, since
one IMU sample held over the gap throws the pose metres off. The filter is
re-seated instead on a foot that stood through it (a landmark before, loaded
now): the base pose from that foot and the legs' kinematics, its covariance
from the foot's, the velocity zero with ``gap_velocity_sigma``; the other
loaded foot is anchored anew. Counted (``EstimatorStats.gaps``) and said on
the estimate (``BasePoseEstimate.reseated``). With no such foot there is
nothing to stand on: :class:`EstimatorGapError`, nothing changed, until
:meth:`BaseEstimator.start` places the robot again.

Pure: numpy in, numpy out; the caller supplies the sample period.
"""

from __future__ import annotations

import math

import numpy as np

from runtime.angles import quaternion_matrix, rz, yaw_of
from runtime.estimation.base_pose_estimate import BasePoseEstimate, EstimatorStats
from runtime.estimation.estimator_errors import (
    EstimatorGapError,
    EstimatorInputError,
    finite_reading,
)
from runtime.estimation.estimator_params import EstimatorParams
from runtime.estimation.leg_kinematics import SIDES, LegKinematics, SoleInImu
from runtime.estimation.lie import exp_so3, left_jacobian, log_so3, skew
from runtime.estimation.sole_springs import sole_compression

__all__ = ["BaseEstimator", "BasePoseEstimate", "EstimatorGapError", "EstimatorInputError",
           "EstimatorParams", "EstimatorStats"]

DEG = math.pi / 180.0
GRAVITY = np.array([0.0, 0.0, -9.81])  # [m/s^2] world
UP = np.array([0.0, 0.0, 1.0])
N_STATE = 24
# slices of the error state
ROT, VEL, POS, BIAS = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12)
FOOT_POS = {"left": slice(12, 15), "right": slice(18, 21)}
FOOT_ROT = {"left": slice(15, 18), "right": slice(21, 24)}
VECTOR_BLOCKS = (VEL, POS, FOOT_POS["left"], FOOT_POS["right"])  # coupled to xi_R
I3 = np.eye(3)
I3.flags.writeable = False
I_STATE = np.eye(N_STATE)
I_STATE.flags.writeable = False


class BaseEstimator:
    """Contact-aided invariant EKF: :meth:`start` once, then one :meth:`update` per sample.

    Args:
        kinematics: Sole poses in the IMU frame from the encoders.
        params: Noise model and contact rules.
    """

    def __init__(self, kinematics: LegKinematics, params: EstimatorParams | None = None) -> None:
        self.kin = kinematics
        self.params = params or EstimatorParams()
        p = self.params
        step = 2.0 * math.pi / 2 ** p.encoder_bits if p.encoder_bits > 0 else 0.0  # [rad]
        self._encoder_variance = step * step / 12.0  # uniform quantisation error
        self.R = np.eye(3)
        self.v = np.zeros(3)
        self.p = np.zeros(3)
        self.bias = np.zeros(3)
        self.feet = {side: (np.zeros(3), np.eye(3)) for side in SIDES}  # (d, Z) world
        self.contact = {side: False for side in SIDES}  # a landmark (standing foot)
        self.loaded = {side: False for side in SIDES}  # measured this sample
        self._unloaded_s = {side: 0.0 for side in SIDES}  # [s] since the foot was loaded
        self.P = np.eye(N_STATE)
        self.stats = EstimatorStats()
        self._since_tilt = 0.0  # [s]
        self._last_gyro: np.ndarray | None = None  # [rad/s] the previous sample's rate
        self._started = False

    @property
    def started(self) -> bool:
        """Whether :meth:`start` has placed the robot."""
        return self._started

    # --- set-up ------------------------------------------------------------------------

    def start(self, joints: np.ndarray, imu_quaternion: np.ndarray, left_sole: np.ndarray,
              right_sole: np.ndarray, fsr_left: np.ndarray | None = None,
              fsr_right: np.ndarray | None = None) -> BasePoseEstimate:
        """Place the robot standing on two soles of known world pose (x, y, z, yaw).

        The poses are the ground under the soles (footholds, as plans write them);
        the FSR loads [N] (default none) say how far the soles sink into it. Roll
        and pitch come from the inertial unit, the heading from the left sole's
        yaw (the inertial unit's yaw is not trusted), the position from both
        soles; both feet are landmarks from here on.
        """
        joints = finite_reading("joints", joints, (self.kin.joint_count,))
        quat = finite_reading("imu_quaternion", imu_quaternion, (4,))
        left = finite_reading("left_sole", left_sole, (4,))
        right = finite_reading("right_sole", right_sole, (4,))
        fsr = {side: np.zeros(4) if value is None else finite_reading(f"fsr_{side}", value, (4,))
               for side, value in (("left", fsr_left), ("right", fsr_right))}
        if np.linalg.norm(quat) < 0.5:
            raise EstimatorInputError("imu_quaternion", "not a rotation")
        p = self.params
        soles = self.kin.soles(joints)
        imu = quaternion_matrix(quat)
        level = rz(-yaw_of(imu)) @ imu  # roll and pitch of the inertial unit, heading 0
        self.R = rz(float(left[3]) - yaw_of(level @ soles["left"].rotation)) @ level
        anchors = {"left": left[:3], "right": right[:3]}
        sunk = {side: anchors[side] + self._compression(fsr[side])[0] for side in SIDES}
        self.p = np.mean([sunk[s] - self.R @ soles[s].position for s in SIDES], axis=0)
        self.v = np.zeros(3)
        self.bias = np.zeros(3)
        p_add = np.zeros((N_STATE, N_STATE))
        tilt, yaw = p.initial_tilt_sigma_deg * DEG, p.initial_yaw_sigma_deg * DEG
        p_add[ROT, ROT] = np.diag([tilt ** 2, tilt ** 2, yaw ** 2])
        p_add[VEL, VEL] = I3 * p.initial_velocity_sigma ** 2
        p_add[POS, POS] = I3 * p.initial_position_sigma_m ** 2
        p_add[BIAS, BIAS] = I3 * (p.gyro_bias_sigma_dps * DEG) ** 2
        for side in SIDES:  # placeholders until the feet are anchored below
            p_add[FOOT_POS[side], FOOT_POS[side]] = I3
            p_add[FOOT_ROT[side], FOOT_ROT[side]] = I3
        t_inv = self._t_inverse()
        self.P = t_inv @ p_add @ t_inv.T
        for side in SIDES:
            self._anchor(side, soles[side], fsr[side])
            self.contact[side] = self.loaded[side] = True
            self._unloaded_s[side] = 0.0
        self._since_tilt = 0.0
        self._last_gyro = None
        self.stats = EstimatorStats()
        self._started = True
        return self.estimate()

    # --- the filter --------------------------------------------------------------------

    def update(self, joints: np.ndarray, imu_quaternion: np.ndarray, gyro: np.ndarray,
               accelerometer: np.ndarray, fsr_left: np.ndarray, fsr_right: np.ndarray,
               dt: float) -> BasePoseEstimate:
        """Advance by one sensor sample ``dt`` [s] after the previous one.

        Raises:
            EstimatorInputError: A reading is not finite or has the wrong shape, or
                ``dt`` is not positive; nothing is changed then.
        """
        if not self._started:
            raise RuntimeError("start() the estimator first")
        joints = finite_reading("joints", joints, (self.kin.joint_count,))
        quat = finite_reading("imu_quaternion", imu_quaternion, (4,))
        omega = finite_reading("gyro", gyro, (3,))
        accel = finite_reading("accelerometer", accelerometer, (3,))
        fsr = {"left": finite_reading("fsr_left", fsr_left, (4,)),
               "right": finite_reading("fsr_right", fsr_right, (4,))}
        forces = {side: float(np.sum(np.clip(fsr[side], 0.0, None))) for side in SIDES}
        if not (math.isfinite(dt) and dt > 0.0):
            raise EstimatorInputError("dt", f"must be > 0, got {dt}")
        if dt > self.params.max_update_dt_s:
            return self._reseat(joints, fsr, forces, dt)
        # the gyro samples the rate at each instant: its mean over the period is the
        # mean of the two ends (the latest alone lags the orientation by dt / 2, ~0.15
        # deg of tilt at the torso's 0.5 rad/s sway)
        previous = omega if self._last_gyro is None else self._last_gyro
        self._propagate(0.5 * (previous + omega), accel, dt)
        self._last_gyro = omega
        soles = self.kin.soles(joints)
        for side in SIDES:
            loaded = forces[side] >= self.params.contact_force_n
            self.loaded[side] = loaded
            if not loaded:
                self._unloaded_s[side] += dt
                if self._unloaded_s[side] >= self.params.lift_time_s - 1e-9:
                    self.contact[side] = False  # lifted: the landmark goes
                continue
            self._unloaded_s[side] = 0.0
            if not self.contact[side]:
                self._anchor(side, soles[side], fsr[side])  # touch-down: a new landmark
                self.contact[side] = True
                self.stats.touchdowns += 1
            else:
                self._correct_foot(side, soles[side], fsr[side])
        self._since_tilt += dt
        if self.params.tilt_sigma_deg > 0.0 and self._since_tilt >= self.params.tilt_period_s:
            self._since_tilt = 0.0
            if float(np.linalg.norm(quat)) > 0.5:
                self._correct_tilt(quaternion_matrix(quat))
        self.stats.updates += 1
        return self.estimate()

    def _reseat(self, joints: np.ndarray, fsr: dict[str, np.ndarray],
                forces: dict[str, float], gap_s: float) -> BasePoseEstimate:
        """After a gap of ``gap_s`` [s]: the base from a foot that stood through it."""
        p = self.params
        loaded = {side: forces[side] >= p.contact_force_n for side in SIDES}
        stood = [side for side in SIDES if self.contact[side] and loaded[side]]
        if not stood:
            self.stats.gaps_refused += 1
            why = ("no foot is loaded now" if not any(loaded.values())
                   else "no foot loaded now stood before it")
            raise EstimatorGapError(gap_s, p.max_update_dt_s, why)
        soles = self.kin.soles(joints)
        side = stood[0]  # the left one if both stood, as start() takes the heading from it
        ground, ground_rotation = self.feet[side]
        offset, tilt = self._compression(fsr[side])
        sole_rotation = ground_rotation @ tilt  # the loaded sole in the world
        self.R = sole_rotation @ soles[side].rotation.T
        self.p = ground + ground_rotation @ offset - self.R @ soles[side].position
        self.v = np.zeros(3)
        # xi_p = xi_d + R n_pos, xi_R = xi_Z + R n_rot: the base from the foot's landmark
        a = np.zeros((6, N_STATE))
        a[:3, FOOT_POS[side]] = I3
        a[3:, FOOT_ROT[side]] = I3
        b = np.zeros((6, 6))
        b[:3, :3] = b[3:, 3:] = self.R
        rows = np.r_[np.arange(N_STATE)[POS], np.arange(N_STATE)[ROT]]
        cross = a @ self.P
        self.P[rows, :] = cross
        self.P[:, rows] = cross.T
        self.P[np.ix_(rows, rows)] = (a @ self.P @ a.T
                                      + b @ self._measurement_noise(soles[side]) @ b.T)
        self.P[VEL, :] = 0.0
        self.P[:, VEL] = 0.0
        self.P[VEL, VEL] = I3 * p.gap_velocity_sigma ** 2
        for other in SIDES:
            self._unloaded_s[other] = 0.0 if loaded[other] else p.lift_time_s
            self.loaded[other] = loaded[other]
            self.contact[other] = loaded[other]
            if other != side and loaded[other]:
                self._anchor(other, soles[other], fsr[other])  # where it is now
        self.P = 0.5 * (self.P + self.P.T)
        self._last_gyro = None
        self._since_tilt = p.tilt_period_s  # the gravity direction at the next sample
        self.stats.gaps += 1
        self.stats.longest_gap_s = max(self.stats.longest_gap_s, gap_s)
        self.stats.updates += 1
        reason = (f"an update over {gap_s:.3f} s (max_update_dt_s {p.max_update_dt_s:g} s): "
                  f"re-seated on the {side} foot")
        return self.estimate(reseated=reason)

    def _t(self) -> np.ndarray:
        """Additive error = T @ xi (position-like blocks: delta x = xi_x - [x]x xi_R)."""
        t = np.eye(N_STATE)
        for block, value in zip(VECTOR_BLOCKS, self._vectors(), strict=True):
            t[block, ROT] = -skew(value)
        return t

    def _t_inverse(self) -> np.ndarray:
        t = np.eye(N_STATE)
        for block, value in zip(VECTOR_BLOCKS, self._vectors(), strict=True):
            t[block, ROT] = skew(value)
        return t

    def _vectors(self) -> tuple[np.ndarray, ...]:
        return self.v, self.p, self.feet["left"][0], self.feet["right"][0]

    def _propagate(self, omega: np.ndarray, accel: np.ndarray, dt: float) -> None:
        p = self.params
        rate = omega - self.bias  # [rad/s] IMU frame
        t_before = self._t()
        step = rate * dt
        self.R = self.R @ exp_so3(step)
        # the accelerometer's sample is in the IMU frame at the end of the period (the
        # mean acceleration over it): rotating it with the orientation at the start
        # instead tilts gravity by the rotation over one period (0.3 deg at 0.5 rad/s)
        world_accel = self.R @ accel + GRAVITY
        self.p = self.p + self.v * dt + 0.5 * world_accel * dt * dt
        self.v = self.v + world_accel * dt
        # additive-error transition (world-frame rotation error)
        f = np.eye(N_STATE)
        f[ROT, BIAS] = -self.R @ _right_jacobian(step) * dt
        specific = skew(self.R @ accel)
        f[VEL, ROT] = -specific * dt
        f[VEL, BIAS] = -specific @ f[ROT, BIAS] * dt
        f[POS, ROT] = -0.5 * specific * dt * dt
        f[POS, BIAS] = 0.5 * f[VEL, BIAS] * dt
        f[POS, VEL] = I3 * dt
        q = np.zeros((N_STATE, N_STATE))
        q[ROT, ROT] = I3 * (p.gyro_noise_density_dps * DEG) ** 2 * dt
        acc = p.accel_noise_density ** 2
        q[VEL, VEL] = I3 * acc * dt
        q[POS, POS] = I3 * acc * dt ** 3 / 4.0
        q[POS, VEL] = q[VEL, POS] = I3 * acc * dt * dt / 2.0
        q[BIAS, BIAS] = I3 * (p.gyro_bias_walk_dps * DEG) ** 2 * dt
        tilt, yaw = p.foot_tilt_density_dps * DEG, p.foot_yaw_density_dps * DEG
        for side in SIDES:
            if not self.contact[side]:
                continue
            held = self.loaded[side]  # a foot bouncing off the ground may slip
            slip = p.foot_slip_density if held else p.bounce_slip_density
            spin = yaw if held else p.bounce_yaw_density_dps * DEG
            q[FOOT_POS[side], FOOT_POS[side]] = I3 * slip ** 2 * dt
            q[FOOT_ROT[side], FOOT_ROT[side]] = np.diag([tilt ** 2, tilt ** 2, spin ** 2]) * dt
        t_after_inv = self._t_inverse()
        phi = t_after_inv @ f @ t_before
        self.P = phi @ self.P @ phi.T + t_after_inv @ q @ t_after_inv.T
        self.P = 0.5 * (self.P + self.P.T)

    def _measurement_noise(self, sole: SoleInImu) -> np.ndarray:
        p = self.params
        jac = sole.jacobian
        noise = self._encoder_variance * (jac @ jac.T)
        noise[:3, :3] += I3 * p.kinematics_position_floor_m ** 2
        tilt, yaw = p.kinematics_rotation_floor_deg * DEG, p.kinematics_yaw_floor_deg * DEG
        noise[3:, 3:] += np.diag([tilt * tilt, tilt * tilt, yaw * yaw])  # IMU axes: upright
        return noise

    def _compression(self, fsr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return sole_compression(fsr, self.params)

    def _anchor(self, side: str, sole: SoleInImu, fsr: np.ndarray) -> None:
        """Put foot ``side`` where the kinematics see it, its covariance from the base's.

        The landmark is the ground under the sole: the sole frame without what it
        sinks and rocks under its FSR loads ``fsr`` [N].
        """
        offset, tilt = self._compression(fsr)
        ground_rotation = self.R @ sole.rotation @ tilt.T
        self.feet[side] = (self.p + self.R @ sole.position - ground_rotation @ offset,
                           ground_rotation)
        # xi_d = xi_p - R n_pos, xi_Z = xi_R - R n_rot (n: the kinematics' error)
        a = np.zeros((6, N_STATE))
        a[:3, POS] = I3
        a[3:, ROT] = I3
        b = np.zeros((6, 6))
        b[:3, :3] = b[3:, 3:] = -self.R
        rows = np.r_[np.arange(N_STATE)[FOOT_POS[side]], np.arange(N_STATE)[FOOT_ROT[side]]]
        cross = a @ self.P
        self.P[rows, :] = cross
        self.P[:, rows] = cross.T
        self.P[np.ix_(rows, rows)] = (a @ self.P @ a.T
                                      + b @ self._measurement_noise(sole) @ b.T)
        self.stats.refused_in_row[side] = 0

    def _correct_foot(self, side: str, sole: SoleInImu, fsr: np.ndarray) -> None:
        ground, ground_rotation = self.feet[side]
        offset, tilt = self._compression(fsr)
        lever = ground_rotation @ offset
        d = ground + lever  # where the loaded sole frame is
        z = ground_rotation @ tilt
        rt = self.R.T
        residual = np.concatenate([sole.position - rt @ (d - self.p),
                                   log_so3(sole.rotation @ (rt @ z).T)])
        h_add = np.zeros((6, N_STATE))
        h_add[:3, ROT] = rt @ skew(d - self.p)
        h_add[:3, POS] = -rt
        h_add[:3, FOOT_POS[side]] = rt
        h_add[:3, FOOT_ROT[side]] = -rt @ skew(lever)
        h_add[3:, ROT] = -rt
        h_add[3:, FOOT_ROT[side]] = rt
        h = h_add @ self._t()  # the invariant form: no rotation term in the position rows
        if self._kalman(h, residual, self._measurement_noise(sole)):
            self.stats.measurements += 1
            self.stats.refused_in_row[side] = 0
            return
        self.stats.refused += 1
        self.stats.refused_in_row[side] += 1
        if self.stats.refused_in_row[side] >= self.params.reanchor_after:
            self._anchor(side, sole, fsr)  # it moved: a new landmark where it is now
            self.stats.reanchored += 1

    def _correct_tilt(self, measured: np.ndarray) -> None:
        """The inertial unit's gravity direction (roll and pitch; its yaw plays no part)."""
        residual = measured.T @ UP - self.R.T @ UP
        h_add = np.zeros((3, N_STATE))
        h_add[:, ROT] = self.R.T @ skew(UP)
        sigma = self.params.tilt_sigma_deg * DEG
        if self._kalman(h_add @ self._t(), residual, I3 * sigma * sigma, gate=False):
            self.stats.tilt_updates += 1

    def _kalman(self, h: np.ndarray, residual: np.ndarray, noise: np.ndarray,
                gate: bool = True) -> bool:
        """One EKF correction in xi coordinates; False if the measurement is refused."""
        ph = self.P @ h.T
        s = h @ ph + noise
        s_inv = np.linalg.inv(s)
        if gate:
            for part in (slice(0, 3), slice(3, 6)):
                r = residual[part]
                if float(r @ np.linalg.solve(s[part, part], r)) > self.params.gate_chi2:
                    return False
        gain = ph @ s_inv
        xi = gain @ residual
        ikh = I_STATE - gain @ h
        self.P = ikh @ self.P @ ikh.T + gain @ noise @ gain.T  # Joseph form
        self.P = 0.5 * (self.P + self.P.T)
        self._inject(xi)
        return True

    def _inject(self, xi: np.ndarray) -> None:
        """X <- Exp(xi) X: the group exponential on (R, v, p, d), SO(3) on Z, + on the bias."""
        phi = xi[ROT]
        rot = exp_so3(phi)
        jl = left_jacobian(phi)
        self.R = rot @ self.R
        self.v = rot @ self.v + jl @ xi[VEL]
        self.p = rot @ self.p + jl @ xi[POS]
        self.bias = self.bias + xi[BIAS]
        for side in SIDES:
            d, z = self.feet[side]
            self.feet[side] = (rot @ d + jl @ xi[FOOT_POS[side]],
                               exp_so3(xi[FOOT_ROT[side]]) @ z)

    # --- output ------------------------------------------------------------------------

    def estimate(self, reseated: str = "") -> BasePoseEstimate:
        """The torso pose and its covariance now (``reseated``: why a gap re-seated it)."""
        rot_ti = self.kin.imu_in_torso_rotation
        torso_rotation = self.R @ rot_ti.T
        torso_position = self.p - torso_rotation @ self.kin.imu_in_torso_position
        # delta p_torso = xi_p - [p_torso]x xi_R, delta theta = xi_R
        out = np.zeros((6, N_STATE))
        out[:3, POS] = I3
        out[:3, ROT] = -skew(torso_position)
        out[3:, ROT] = I3
        covariance = out @ self.P @ out.T
        return BasePoseEstimate(
            position=torso_position, rotation=torso_rotation, velocity=self.v.copy(),
            covariance=0.5 * (covariance + covariance.T),
            contacts=tuple(s for s in SIDES if self.contact[s]), gyro_bias=self.bias.copy(),
            reseated=reseated)

    def foot_pose(self, side: str) -> np.ndarray:
        """(x, y, z, yaw) of a foot's landmark (where it stands, or last stood)."""
        d, z = self.feet[side]
        return np.array([*d, yaw_of(z)])


def _right_jacobian(phi: np.ndarray) -> np.ndarray:
    return left_jacobian(-phi)
