"""Balance state from NAO's own sensors: CoM position and velocity, measured ZMP, foot loads.

Pure: numpy in, numpy out. Every control period the walking controller hands
in the joint encoders, the inertial unit's orientation and the eight foot
force sensors (FSRs), plus where it believes each sole stands (its plan and
touch-down estimates). Out come:

- the **CoM** in the world, by kinematic-inertial estimation: forward
  kinematics of the encoders with the torso's roll and pitch from the
  inertial unit, anchored at the loaded sole(s). The heading is taken from
  the anchor sole's estimated yaw, not from the inertial unit, whose yaw is
  integrated from the gyro and drifts;
- its **velocity**, differentiated and low-pass filtered;
- the **ZMP** measured as the centre of the FSR forces, each sensor placed by
  the same kinematics;
- each foot's **load** [N] and its share of the total.

Where the robot tilts over a sole's edge, the CoM estimate moves with the
tilt (the IMU sees it): that is the error the stabiliser must see, and the
one an open-loop controller cannot.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from runtime.angles import quaternion_matrix, rz, yaw_of
from runtime.config import param

# FSR positions (x, y) in the sole frame [m], order FL, FR, RL, RR: the ankle-frame
# positions of NAO's documentation (shared/reference/nao-sensors.md) minus the
# ankle-to-sole offset of the URDF (0.02, +-0.003) m.
_ANKLE_TO_SOLE = {"left": np.array([0.02, 0.003]), "right": np.array([0.02, -0.003])}
FSR_IN_SOLE = {
    "left": np.array([[0.07025, 0.0299], [0.07025, -0.0231],
                      [-0.03025, 0.0299], [-0.02965, -0.0191]]) - _ANKLE_TO_SOLE["left"],
    "right": np.array([[0.07025, 0.0231], [0.07025, -0.0299],
                       [-0.03025, 0.0191], [-0.02965, -0.0299]]) - _ANKLE_TO_SOLE["right"],
}
SIDES = ("left", "right")


@dataclass(frozen=True)
class BalanceParams:
    """Filters and thresholds of the balance estimate."""

    velocity_cutoff: float = param(
        12.0, unit="Hz", gt=0.0,
        doc="(ours) cut-off of the first-order filter on the differentiated CoM: above "
            "the walking dynamics (omega ~ 1 Hz), below the servo chatter")
    contact_force: float = param(
        4.0, unit="N", ge=0.0,
        doc="(ours) a foot carrying less than this is not loaded (NAO's FSRs read 0-25 N "
            "each; 4 N is under a tenth of the robot's weight)")


@dataclass(frozen=True)
class BalanceEstimate:
    """The robot's balance state at one instant (world frame of the plan)."""

    com: np.ndarray  # (3,) [m]
    com_velocity: np.ndarray  # (3,) [m/s]
    zmp: np.ndarray | None  # (3,) [m] centre of the FSR forces; None with no load
    force: dict[str, float]  # [N] normal load per foot
    tilt: np.ndarray  # (2,) [rad] torso roll, pitch (inertial unit)

    @property
    def left_share(self) -> float | None:
        """Left foot's share of the total load (None with no load)."""
        total = self.force["left"] + self.force["right"]
        return self.force["left"] / total if total > 0.0 else None

    def loaded(self, side: str, threshold: float) -> bool:
        """Whether foot ``side`` carries at least ``threshold`` [N]."""
        return self.force[side] >= threshold


def tilt_of(rotation: np.ndarray) -> np.ndarray:
    """(roll, pitch) [rad] of a rotation (ZYX Euler angles)."""
    pitch = math.asin(max(-1.0, min(1.0, -float(rotation[2, 0]))))
    roll = math.atan2(float(rotation[2, 1]), float(rotation[2, 2]))
    return np.array([roll, pitch])


class BalanceEstimator:
    """Kinematic-inertial CoM, measured ZMP and foot loads, one :meth:`update` per period.

    Args:
        model: Pinocchio model of the robot with a free-flyer root (the IK's).
        joint_q_index: Configuration index of each measured joint (URDF joint order).
        sole_frames: Frame id of each sole.
        control_period: [s] between updates.
        params: Filters and thresholds.
    """

    def __init__(self, model: pin.Model, joint_q_index: np.ndarray,
                 sole_frames: dict[str, int], control_period: float,
                 params: BalanceParams | None = None) -> None:
        self.model = model
        self.data = model.createData()
        self.params = params or BalanceParams()
        self._iq = np.asarray(joint_q_index)
        self._frames = sole_frames
        self.dt = control_period
        tau = 1.0 / (2.0 * math.pi * self.params.velocity_cutoff)
        self._alpha = control_period / (tau + control_period)
        self._last_com: np.ndarray | None = None
        self._velocity = np.zeros(3)

    def reset(self) -> None:
        """Forget the velocity history (e.g. after a pause in the sensor stream)."""
        self._last_com = None
        self._velocity = np.zeros(3)

    def update(self, joints: np.ndarray, imu_quaternion: np.ndarray,
               fsr: dict[str, np.ndarray], soles: dict[str, np.ndarray]) -> BalanceEstimate:
        """Estimate the balance state.

        Args:
            joints: Encoder angles [rad], URDF joint order.
            imu_quaternion: Torso orientation (x, y, z, w); only roll and pitch are used.
            fsr: Four FSR forces [N] per foot (FL, FR, RL, RR).
            soles: Believed world pose (x, y, z, yaw) of each sole.
        """
        q = pin.neutral(self.model)
        q[self._iq] = joints
        pin.framesForwardKinematics(self.model, self.data, q)
        com_base = np.array(pin.centerOfMass(self.model, self.data, q, False))
        imu = quaternion_matrix(imu_quaternion)
        level = rz(-yaw_of(imu)) @ imu  # the IMU's roll and pitch, heading 0
        force = {side: float(np.clip(np.asarray(fsr[side], dtype=np.float64), 0.0, None).sum())
                 for side in SIDES}
        total = force["left"] + force["right"]
        threshold = self.params.contact_force
        weights = {side: (force[side] if force[side] >= threshold else 0.0) for side in SIDES}
        if weights["left"] + weights["right"] <= 0.0:
            weights = {"left": 1.0, "right": 1.0}  # in the air or no FSRs: both anchors
        rotations = {}
        positions = {}
        for side in SIDES:
            sole = self.data.oMf[self._frames[side]]
            rel_rot = level @ sole.rotation  # sole orientation with the torso levelled
            # heading such that this sole has its believed yaw
            rot = rz(float(soles[side][3]) - yaw_of(rel_rot)) @ level
            anchor = np.asarray(soles[side][:3], dtype=np.float64)
            positions[side] = anchor - rot @ np.array(sole.translation)
            rotations[side] = rot
        wsum = weights["left"] + weights["right"]
        base_position = sum(weights[s] * positions[s] for s in SIDES) / wsum
        base_rotation = rotations["left"] if weights["left"] >= weights["right"] \
            else rotations["right"]
        com = base_position + base_rotation @ com_base
        # the ZMP: every loaded FSR placed by the same kinematics
        zmp = None
        if total >= threshold:
            acc = np.zeros(3)
            for side in SIDES:
                sole = self.data.oMf[self._frames[side]]
                values = np.clip(np.asarray(fsr[side], dtype=np.float64), 0.0, None)
                for k in range(4):
                    local = np.array([FSR_IN_SOLE[side][k, 0], FSR_IN_SOLE[side][k, 1], 0.0])
                    point = base_position + base_rotation @ (
                        np.array(sole.translation) + np.array(sole.rotation) @ local)
                    acc += values[k] * point
            zmp = acc / total
        if self._last_com is None:
            self._velocity = np.zeros(3)
        else:
            raw = (com - self._last_com) / self.dt
            self._velocity = self._velocity + self._alpha * (raw - self._velocity)
        self._last_com = com
        return BalanceEstimate(com=com, com_velocity=self._velocity.copy(), zmp=zmp,
                               force=force, tilt=tilt_of(imu))


class HeadingDrift:
    """The inertial unit's heading drift while the robot stands still (the gyro's yaw bias).

    NAO's heading is integrated from the gyro and drifts (about 0.2 deg/s); a
    standing robot does not turn, so the slope of its heading over the last
    ``window`` seconds is the drift, which the next plan takes out. Walking
    clears it (the feet turn then).

    The window is long because the plan walks with what is left of the fit:
    the slope of the gyro's random walk (0.03 deg/s/sqrt(Hz), robot_sim.sensors)
    over T seconds is uncertain by about 0.033 / sqrt(T) deg/s, 0.015 deg/s over
    5 s and 0.006 over 30 s; over a 30 s walk that is a heading 0.45 against
    0.18 deg off, landings 12 against 5 mm off at 1.5 m. A robot waiting for
    its plan stands 10-20 s (the stack in lockstep); all of it is used.
    """

    def __init__(self, window: float = 30.0, minimum: float = 1.5) -> None:
        self.window = window  # [s] longest history kept
        self.minimum = minimum  # [s] shorter than this tells nothing better than the prepare
        self._t: collections.deque[float] = collections.deque()
        self._yaw: collections.deque[float] = collections.deque()

    def add(self, t: float, quaternion: np.ndarray) -> None:
        """One reading at time ``t`` [s] of the inertial unit's orientation (x, y, z, w)."""
        q = np.asarray(quaternion, dtype=np.float64)
        if q.shape != (4,) or not np.all(np.isfinite(q)) or float(np.linalg.norm(q)) < 0.5:
            return
        x, y, z, w = q / np.linalg.norm(q)
        self._t.append(float(t))
        self._yaw.append(math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
        while self._t and self._t[-1] - self._t[0] > self.window:
            self._t.popleft()
            self._yaw.popleft()

    def clear(self) -> None:
        """Forget the history."""
        self._t.clear()
        self._yaw.clear()

    def rate(self) -> float | None:
        """Drift [rad/s], or None below ``minimum`` seconds of standing."""
        if len(self._t) < 10 or self._t[-1] - self._t[0] < self.minimum:
            return None
        return float(np.polyfit(np.asarray(self._t) - self._t[0], np.unwrap(self._yaw), 1)[0])
