"""Balance feedback for a position-controlled humanoid: DCM feedback and foot force control.

Pure: numpy in, numpy out. The gait generator plans the CoM and ZMP; the
kinematic controller tracks them with stiff joint servos. Open loop, the true
CoM drifts away from the plan (the feet roll on their edges, soles compress,
one foot of a double support takes all the load) while the IK meets its own
CoM target. The stabiliser closes the loop from the robot's own sensors
(:mod:`runtime.gait.balance`), after the structure of Caron's
``lipm_walking_controller`` stabiliser (DCM feedback, force distribution
between the feet, foot force difference control) adapted to joint position
control:

- **DCM feedback.** The divergent component of motion xi = c + c'/omega
  is what falls; its error e = xi_est - xi_ref grows at rate omega if left
  alone. The CoM command of the IK is moved against it:
  ``c_cmd = c_ref - (k_p e + k_i int(e))``, saturated. Moving the commanded
  CoM back over the support accelerates the body back, which moves the ZMP
  forward of the error, the way a DCM controller's ZMP feedback does.
- **Foot force difference control** (double support). The planned ZMP fixes
  how the load should split between the feet; the FSRs tell how it does. A
  foot that carries less than its share is lowered and the other raised
  (an admittance on the difference of their heights), so a sub-millimetre
  height mismatch between two stiff legs no longer decides which foot takes
  the load. The difference decays when the feet are not both loaded.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from runtime.config import param
from runtime.gait.balance import BalanceEstimate


@dataclass(frozen=True)
class StabilizerParams:
    """Gains and limits of the balance feedback (``enabled = false``: open loop)."""

    enabled: bool = param(
        True, doc="(ours) close the balance loop; false = the thesis' open-loop tracking of "
                  "the planned CoM. Measured on the simulated NAO with ~1 mm-compliant soles "
                  "(robot_sim.gait_trials, 2 start delays): open loop, sideways walks fall "
                  "and full-width stairs land 6-15 mm off; with the ankle damping and the "
                  "force difference control below every flat trial lands within 2 mm and the "
                  "stairs within 6 mm (on rigid rubber-only soles open loop was the better)")
    dcm_gain: float = param(
        0.0, ge=0.0, le=5.0,
        doc="(ours) k_p: CoM command offset per metre of DCM error (0: measured in closed "
            "loop, a CoM shift of a stiff position-controlled body first swings the ZMP "
            "the wrong way, and 0.3-1.0 rocked flat walks that walk open loop)")
    dcm_integral_gain: float = param(
        0.0, unit="1/s", ge=0.0, le=50.0,
        doc="(ours) k_i: offset per metre-second of DCM error (removes the steady lean "
            "that model errors leave)")
    integral_leak: float = param(
        1.0, unit="s", gt=0.0,
        doc="(ours) time constant with which the integral forgets (it must not wind up "
            "while a foot rolls)")
    velocity_weight: float = param(
        1.0, ge=0.0, le=1.0,
        doc="(ours) weight of the velocity term in the error: 1 = the DCM c + c'/omega, "
            "0 = the CoM position alone")
    offset_cutoff: float = param(
        0.0, unit="Hz", ge=0.0,
        doc="(ours) first-order low-pass on the CoM offset (0 = none): a stiff position-"
            "controlled body answers a fast CoM shift with a ZMP swing the wrong way first")
    max_com_offset: float = param(0.03, unit="m", ge=0.0,
                                  doc="(ours) largest CoM command offset per axis")
    force_admittance: float = param(
        5e-3, unit="m/(N s)", ge=0.0,
        doc="(ours) foot force difference control: rate of the feet's height difference "
            "per newton of load difference error (lipm_walking_controller uses 1e-4 on "
            "HRP-4; NAO weighs 5.4 kg). 5e-3 measured on stairs-up-4cm-20cm: landings "
            "within 4.7 mm against 13.7 mm at 0 (the front foot on the upper tread took no "
            "load in double support; the unloaded feet slid 2-6 mm per step)")
    force_height_limit: float = param(0.006, unit="m", ge=0.0,
                                      doc="(ours) largest height difference it commands")
    force_height_decay: float = param(
        0.2, unit="s", gt=0.0,
        doc="(ours) time constant with which the height difference returns to zero "
            "outside double support (never a jump)")
    ankle_gyro_gain: float = param(
        0.05, unit="s", ge=0.0, le=1.0,
        doc="(ours) ankle damping: each grounded ankle's pitch and roll targets move by this "
            "times the torso's filtered angular velocity (gyro), pressing the sole's edge "
            "that the body rolls towards into the ground (the gyro balancing of NAO walking "
            "engines); damps the rocking mode of stiff legs on a stiff floor")
    gyro_cutoff: float = param(15.0, unit="Hz", gt=0.0,
                               doc="(ours) first-order low-pass on the gyro for the damping")
    min_double_support_load: float = param(
        10.0, unit="N", ge=0.0,
        doc="(ours) force difference control acts only when the feet carry this much "
            "together (not in the air, not at the start of a touch-down)")


@dataclass(frozen=True)
class StabilizerOutput:
    """Corrections for the kinematic controller."""

    com_offset: np.ndarray  # (3,) [m] added to the CoM reference
    foot_height: dict[str, float]  # [m] added to each grounded sole's height
    ankle: np.ndarray  # (2,) [rad] added to each grounded ankle's (roll, pitch) targets
    dcm_error: np.ndarray  # (2,) [m] xi_est - xi_ref (for logs)


@dataclass
class _State:
    integral: np.ndarray = field(default_factory=lambda: np.zeros(2))
    offset: np.ndarray = field(default_factory=lambda: np.zeros(2))
    gyro: np.ndarray = field(default_factory=lambda: np.zeros(2))
    height_difference: float = 0.0  # [m] left minus right offset


class Stabilizer:
    """One :meth:`update` per control period.

    Args:
        params: Gains and limits.
        omega: The gait's LIP natural frequency [1/s].
        control_period: [s].
    """

    def __init__(self, params: StabilizerParams, omega: float, control_period: float) -> None:
        self.params = params
        self.omega = omega
        self.dt = control_period
        self._state = _State()

    def reset(self) -> None:
        """Zero the integral and the foot height difference."""
        self._state = _State()

    def update(self, com: np.ndarray, com_velocity: np.ndarray, zmp: np.ndarray,
               left_foot: np.ndarray, right_foot: np.ndarray, support: int,
               estimate: BalanceEstimate, gyro: np.ndarray | None = None) -> StabilizerOutput:
        """Corrections for one period.

        Args:
            com: CoM reference [m] (3,).
            com_velocity: Its velocity [m/s] (3,).
            zmp: ZMP reference [m] (3,).
            left_foot: Left sole reference (x, y, z, yaw).
            right_foot: Right sole reference.
            support: 0 double, 1 left, 2 right (the schedule's).
            estimate: The balance state measured this period.
            gyro: Torso angular velocity [rad/s] in the IMU frame (x roll, y pitch).
        """
        p = self.params
        s = self._state
        zero = StabilizerOutput(com_offset=np.zeros(3), foot_height={"left": 0.0, "right": 0.0},
                                ankle=np.zeros(2), dcm_error=np.zeros(2))
        if not p.enabled:
            return zero
        if gyro is not None and p.ankle_gyro_gain > 0.0:
            tau_g = 1.0 / (2.0 * math.pi * p.gyro_cutoff)
            s.gyro = s.gyro + self.dt / (tau_g + self.dt) * (np.asarray(gyro[:2]) - s.gyro)
        ankle = p.ankle_gyro_gain * s.gyro
        k_v = p.velocity_weight / self.omega
        xi_ref = np.asarray(com[:2]) + k_v * np.asarray(com_velocity[:2])
        xi_est = estimate.com[:2] + k_v * estimate.com_velocity[:2]
        error = xi_est - xi_ref
        decay = math.exp(-self.dt / p.integral_leak)
        s.integral = decay * s.integral + error * self.dt
        offset = -(p.dcm_gain * error + p.dcm_integral_gain * s.integral)
        offset = np.clip(offset, -p.max_com_offset, p.max_com_offset)
        if p.offset_cutoff > 0.0:
            tau = 1.0 / (2.0 * math.pi * p.offset_cutoff)
            s.offset = s.offset + self.dt / (tau + self.dt) * (offset - s.offset)
            offset = s.offset
        # foot force difference control
        total = estimate.force["left"] + estimate.force["right"]
        if support == 0 and total >= p.min_double_support_load:
            desired_left = _left_share(zmp, left_foot, right_foot)
            measured_left = estimate.force["left"] / total
            # error > 0: the left carries less than its share -> lower it (negative dz)
            error_force = (desired_left - measured_left) * total
            s.height_difference -= p.force_admittance * error_force * self.dt
            s.height_difference = float(np.clip(s.height_difference, -p.force_height_limit,
                                                p.force_height_limit))
        else:
            s.height_difference *= math.exp(-self.dt / p.force_height_decay)
        heights = {"left": 0.5 * s.height_difference, "right": -0.5 * s.height_difference}
        return StabilizerOutput(com_offset=np.array([offset[0], offset[1], 0.0]),
                                foot_height=heights, ankle=ankle, dcm_error=error)


def _left_share(zmp: np.ndarray, left_foot: np.ndarray, right_foot: np.ndarray) -> float:
    """The left foot's share of the load that puts the ZMP where planned.

    The ZMP projected on the segment between the sole centres: 1 at the left
    sole, 0 at the right one, clipped to [0.1, 0.9] so that neither foot is
    ever asked to unload completely.
    """
    a = np.asarray(left_foot[:2], dtype=np.float64)
    b = np.asarray(right_foot[:2], dtype=np.float64)
    d = b - a
    length2 = float(d @ d)
    if length2 < 1e-9:
        return 0.5
    u = float((np.asarray(zmp[:2]) - a) @ d) / length2  # 0 at the left sole, 1 at the right
    return float(np.clip(1.0 - u, 0.1, 0.9))
