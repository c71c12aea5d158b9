"""Where the feet are: the estimate the walking controller holds its grounded feet at.

A foot that touches down is held exactly where its swing ended (its planned
pose); once it carries its share of the load it is re-anchored, by the
encoders, relative to the other foot, and its target moves there at a bounded
rate (so the legs never fight each other in double support and a foot that
slipped or landed short is not dragged back). The feet's headings come from
the inertial unit (its heading is integrated from the gyro on NAO: its drift
rate, the gyro's yaw bias, is measured while the robot stands and taken out).
Each swing starts from that estimate and ends exactly on the planned pose.

Tried and dropped: taking the feet's headings from the planted foot (leg
odometry, the gyro only for spins above 0.2 deg). The support feet turn by
hundredths of a degree per step without slipping, and those turns add up:
through the whole stack on fresh seeds 4000:4012 it was 7 of 12 within 1 cm
against 12 of 12 (``bench/robustness.py --seeds 4000:4012 --sets generated``).

Pure: sensor readings in, sole targets out (no clock, no I/O).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from runtime.angles import mean_angle, quaternion_matrix, rz, wrap_angle, yaw_of
from runtime.gait.balance import BalanceEstimate
from runtime.gait.generator import GaitReference
from runtime.gait.plan import FootstepPlan
from runtime.gait.schedule import GaitSchedule
from runtime.kinematics.ik import WholeBodyIk

if TYPE_CHECKING:  # the controller's parameters are declared beside the controller
    from runtime.gait.controller import ControllerParams


class FootEstimator:
    """The controller's estimate of each sole's pose, and the sole targets it derives.

    Args:
        params: The controller's parameters (its ``reanchor_*`` and
            ``support_yaw_gain`` settings).
        plan: The plan whose start stance is the first estimate.
        ik: The kinematic model that turns encoder angles into sole poses.
        dt: Control period [s].
        heading_rate: The inertial unit's heading drift [rad/s] measured while
            the robot stood, or None to fit it over the prepare phase.
        prepare_ticks: Length of the controller's prepare phase [periods].
    """

    def __init__(self, params: ControllerParams, plan: FootstepPlan, ik: WholeBodyIk,
                 dt: float, heading_rate: float | None, prepare_ticks: int) -> None:
        self.params = params
        self.ik = ik
        self.dt = dt
        self._prepare_ticks = prepare_ticks
        self._foot_estimate = {"left": plan.start_left.copy(), "right": plan.start_right.copy()}
        self._landed_index = {"left": -1, "right": -1}
        self._lift_offset = {"left": np.zeros(4), "right": np.zeros(4)}
        self._lifted = -1
        self._anchor_pending = {"left": False, "right": False}
        self._anchor_target: dict[str, np.ndarray | None] = {"left": None, "right": None}
        self._heading_offset: float | None = None  # [rad] plan yaw - IMU yaw
        self._heading_rate = heading_rate or 0.0  # [rad/s] IMU heading drift (gyro bias)
        self._heading_rate_known = heading_rate is not None
        self._heading_samples: list[tuple[float, float]] = []

    def estimates(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of the (left, right) sole estimates, (x, y, z, yaw)."""
        return self._foot_estimate["left"].copy(), self._foot_estimate["right"].copy()

    def measure(self, joints: np.ndarray, quaternion: np.ndarray, ticks: int
                ) -> dict[str, np.ndarray]:
        """Each sole relative to the torso, in world orientation: (dx, dy, dz, yaw).

        The yaw is the inertial unit's heading (integrated from the gyro on NAO,
        so it drifts) offset to the plan's frame at the first walking period: it
        drifts with the gyro's yaw bias (about 0.2 deg/s on NAO): its rate is fitted
        while the robot stands in the prepare phase and taken out of every reading.
        """
        torso = quaternion_matrix(quaternion)
        out = {}
        for side, (position, rotation) in self.ik.relative_sole_poses(joints).items():
            out[side] = np.array([*(torso @ position), yaw_of(torso @ rotation)])
        seen = mean_angle(out["left"][3], out["right"][3])
        if self._heading_offset is None:
            believed = mean_angle(self._foot_estimate["left"][3],
                                   self._foot_estimate["right"][3])
            self._heading_offset = wrap_angle(float(believed - seen))
            self._heading_samples = []
        if ticks <= self._prepare_ticks:
            # standing still on the start stance: the heading's drift rate is the gyro's
            # yaw bias; fitted over the prepare phase, then taken out for the whole plan
            self._heading_samples.append((ticks * self.dt, seen))
            if (ticks == self._prepare_ticks and len(self._heading_samples) >= 10
                    and not self._heading_rate_known):
                t, yaw = np.array(self._heading_samples).T
                self._heading_rate = float(np.polyfit(t, np.unwrap(yaw), 1)[0])
                self._heading_offset -= self._heading_rate * float(t[-1] - t[0])
            elif ticks > 1 and self._heading_rate_known:
                self._heading_offset -= self._heading_rate * self.dt
        else:
            self._heading_offset -= self._heading_rate * self.dt
        turn = rz(self._heading_offset)  # the offset turns the relative positions too
        for side in out:
            out[side][:3] = turn @ out[side][:3]
            out[side][3] = out[side][3] + self._heading_offset
        return out

    def targets(self, reference: GaitReference, measured: dict[str, np.ndarray] | None,
                schedule: GaitSchedule, balance: BalanceEstimate | None
                ) -> tuple[np.ndarray, np.ndarray]:
        """IK targets of the soles.

        A foot that touches down is held exactly where its swing ended (its
        planned pose: heights, roll and pitch come from the plan and the map, so
        a foot that is still settling is never captured high or tilted). Once it
        carries its share of the load in the double support that follows, its
        pose relative to the other foot is read from the encoders, and the
        difference (x, y, yaw only) is blended into its estimate at a bounded
        rate: a foot in contact never has its target jumped. The support foot's
        yaw is followed during single support from the change of its measured
        heading since lift-off (gyro-integrated, so the inertial unit's drifting
        absolute yaw cancels out). The swing foot follows the planned path,
        starting from its estimate and blending linearly in s into the exact
        planned pose.
        """
        p = self.params
        swing = schedule.active_swing(reference.t)
        planned = {"left": reference.left_foot, "right": reference.right_foot}
        estimate = self._foot_estimate
        for side in ("left", "right"):
            if swing is not None and swing.side == side:
                continue
            index = _landed_swing(schedule, side, reference.t)
            if index == self._landed_index[side]:
                continue
            self._landed_index[side] = index  # touch-down of this foot
            estimate[side] = planned[side].copy()
            self._anchor_target[side] = None
            self._anchor_pending[side] = index >= 0 and measured is not None
        if measured is not None and swing is None:
            self._reanchor(measured, balance)
        out = {}
        for side in ("left", "right"):
            if swing is not None and swing.side == side:
                support = "right" if side == "left" else "left"
                if self._lifted != swing.index:  # lift-off
                    self._lifted = swing.index
                    self._anchor_pending[side] = False
                    self._anchor_target[side] = None
                    if measured is not None:
                        estimate[support][3] = measured[support][3]
                    offset = estimate[side] - swing.start
                    offset[3] = wrap_angle(float(offset[3]))
                    self._lift_offset[side] = offset
                elif measured is not None and p.support_yaw_gain > 0.0:
                    # the support foot's yaw is observable (gyro + encoders), its position not
                    error = wrap_angle(float(measured[support][3] - estimate[support][3]))
                    estimate[support][3] += p.support_yaw_gain * error
                phase = (reference.t - swing.t_lift) / (swing.t_land - swing.t_lift)
                out[side] = planned[side] + (1.0 - phase) * self._lift_offset[side]
            else:
                self._blend_anchor(side)
                out[side] = estimate[side].copy()
        return out["left"], out["right"]

    def _reanchor(self, measured: dict[str, np.ndarray], balance: BalanceEstimate | None
                  ) -> None:
        """In double support: a landed foot that carries its share gets its measured pose."""
        p = self.params
        for side in ("left", "right"):
            if not self._anchor_pending[side]:
                continue
            if balance is not None:
                total = balance.force["left"] + balance.force["right"]
                if total <= 0.0 or balance.force[side] < p.reanchor_load_share * total:
                    continue  # not settled yet
            anchor = "right" if side == "left" else "left"
            est = self._foot_estimate
            target = est[side].copy()
            target[:2] = est[anchor][:2] + measured[side][:2] - measured[anchor][:2]
            if p.reanchor_height:
                # the map's heights are a few mm off (R2 tolerates 7 mm): take the measured
                # height, within that band around the plan (encoder noise must not walk)
                seen = est[anchor][2] + measured[side][2] - measured[anchor][2]
                target[2] = est[side][2] + float(np.clip(seen - est[side][2],
                                                         -p.reanchor_max_height,
                                                         p.reanchor_max_height))
            target[3] = measured[side][3]
            est[anchor][3] = measured[anchor][3]
            shift = float(np.linalg.norm(target[:2] - est[side][:2]))
            turn = abs(wrap_angle(float(target[3] - est[side][3])))
            self._anchor_pending[side] = False
            if shift <= p.reanchor_max_shift and turn <= p.reanchor_max_turn:
                self._anchor_target[side] = target  # else: a bad reading, keep the plan

    def _blend_anchor(self, side: str) -> None:
        """Move a grounded foot's estimate towards its re-anchored pose at a bounded rate."""
        target = self._anchor_target[side]
        if target is None:
            return
        est = self._foot_estimate[side]
        step = self.params.reanchor_speed * self.dt  # [m] per period
        delta = target[:2] - est[:2]
        dist = float(np.linalg.norm(delta))
        if dist > step:
            delta *= step / dist
        est[:2] += delta
        dz = float(target[2] - est[2])
        est[2] += max(-step, min(step, dz))
        dyaw = wrap_angle(float(target[3] - est[3]))
        max_turn = step / 0.05  # [rad] the same speed at the sole's 5 cm lever
        est[3] += max(-max_turn, min(max_turn, dyaw))
        if dist <= step and abs(dyaw) <= max_turn and abs(dz) <= step:
            self._anchor_target[side] = None


def _landed_swing(schedule: GaitSchedule, side: str, t: float) -> int:
    """Footstep index of ``side``'s last landing by plan time ``t`` (-1 before any)."""
    done = [s.index for s in schedule.swings if s.side == side and s.t_land <= t]
    return done[-1] if done else -1
