"""Footstep timing: when each foot swings, where the ZMP box is, who supports.

The timeline of a plan with footsteps f_1..f_n (thesis Ch. 4.4.1, Fig. 4.3/4.5):

- first double support: the box slides from the start stance midpoint to the
  first support foot;
- for each footstep j: single support (t_SS) on the other foot while foot j
  swings along runtime.swing.swing_path with s = t / t_SS, then double
  support (t_DS) while the box slides linearly to the next support foot
  (a long swing gets a longer single support, TimingParams.max_swing_speed);
- after the last footstep, the final double support slides the box to the
  final stance midpoint, and it stays there.

All functions of time take absolute plan time [s] (0 = start of the first
double support); times before 0 or after the end hold the end values.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from runtime.angles import mean_angle
from runtime.gait.params import LegReach, TimingParams
from runtime.gait.plan import FootstepPlan
from runtime.swing import apex_height, is_level, peak_speed_factor, swing_path, swing_velocity

DOUBLE, LEFT, RIGHT = 0, 1, 2  # support codes (DESIGN 4.3 `support`)


@dataclass(frozen=True)
class Swing:
    """One swing: foot ``side`` moves from ``start`` to ``end`` during [t_lift, t_land]."""

    index: int  # footstep index in the plan
    side: str
    t_lift: float  # [s]
    t_land: float  # [s]
    start: np.ndarray  # (4,) pose at lift-off
    end: np.ndarray  # (4,) planned landing pose
    apex: float  # [m] above the higher foothold


def _other(side: str) -> str:
    return "right" if side == "left" else "left"


def start_stance_box(start_left: np.ndarray, start_right: np.ndarray, frame_yaw: float,
                     half_box: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The ZMP's box over the first double support, in a frame of heading ``frame_yaw``.

    Both feet are loaded, so the ZMP may be anywhere in their support polygon.
    The part of it that is a box in this frame: along the frame's x, where the
    two soles overlap; across, from one sole to the other. Each sole stands for
    the shrunk box ``half_box`` [m] (half sizes, x y z) around its centre, which
    fits inside it at any yaw. None when the soles do not overlap along x (a
    staggered stance).

    Returns: (lower, upper) [2] [m] of (x, y) in the frame.
    """
    c, s = math.cos(frame_yaw), math.sin(frame_yaw)
    feet = np.array([start_left[:2], start_right[:2]], dtype=np.float64)
    along = c * feet[:, 0] + s * feet[:, 1]
    across = -s * feet[:, 0] + c * feet[:, 1]
    lower = np.array([along.max() - half_box[0], across.min() - half_box[1]])
    upper = np.array([along.min() + half_box[0], across.max() + half_box[1]])
    if lower[0] > upper[0]:
        return None
    return lower, upper


class GaitSchedule:
    """Support phases, ZMP box centres and swing-foot references of a plan.

    Args:
        plan: Start stance and footsteps.
        timing: Phase durations.
        reach: Leg reach, for the CoM height caps.
        zmp_half_box: Half sizes [3] [m] of the MPC's shrunk ZMP box; needed for
            ``timing.first_double_support_box = "stance"`` (without it the sliding
            box and ``first_double_support`` apply).
    """

    def __init__(self, plan: FootstepPlan, timing: TimingParams,
                 reach: LegReach | None = None,
                 zmp_half_box: np.ndarray | None = None) -> None:
        reach = reach or LegReach()
        self.plan = plan
        self.timing = timing
        # the horizontal frame the MPC's boxes are aligned with, and the box between the
        # start stance's feet for the first double support (None: the sliding box)
        self.frame_yaw = 0.0  # [rad]
        self.start_box: tuple[np.ndarray, np.ndarray] | None = None
        first_double = timing.first_double_support
        if (timing.first_double_support_box == "stance" and zmp_half_box is not None
                and plan.footsteps):
            self.frame_yaw = mean_angle(float(plan.start_left[3]), float(plan.start_right[3]))
            self.start_box = start_stance_box(plan.start_left, plan.start_right,
                                              self.frame_yaw, np.asarray(zmp_half_box))
            if self.start_box is not None:
                first_double = timing.stance_box_first_double_support
        # [s] plan time at which the first double support ends (0 without footsteps)
        self.first_double_support_end = first_double if plan.footsteps else 0.0
        feet = {"left": plan.start_left.copy(), "right": plan.start_right.copy()}
        t0s: list[float] = []
        t1s: list[float] = []
        c0s: list[np.ndarray] = []
        c1s: list[np.ndarray] = []
        supports: list[int] = []

        z0s: list[float] = []
        z1s: list[float] = []
        caps: list[float] = []

        def add(t0: float, t1: float, c0: np.ndarray, c1: np.ndarray, support: int,
                z_target: tuple[float, float] | None = None,
                cap: float = math.inf) -> None:
            # z_target: ZMP height the cost pulls to, for the "stance-mean" mode; cap: the
            # highest CoM at which the legs reach both footholds of this phase
            z0s.append(float(c0[2]) if z_target is None else z_target[0])
            z1s.append(float(c1[2]) if z_target is None else z_target[1])
            caps.append(cap)
            t0s.append(t0)
            t1s.append(t1)
            c0s.append(np.asarray(c0[:3], dtype=np.float64))
            c1s.append(np.asarray(c1[:3], dtype=np.float64))
            supports.append(support)

        def midpoint() -> np.ndarray:
            return np.asarray(0.5 * (feet["left"][:3] + feet["right"][:3]))

        def on_grid(time: float) -> float:
            # phase boundaries on the control grid as the generator's clock computes it
            # (tick x period): a sum of durations is off by 1e-16 s, and a touch-down
            # would then fall one tick late or land 1e-18 m off its pose
            return round(time / timing.control_period) * timing.control_period

        self.swings: list[Swing] = []
        t = 0.0
        steps = plan.footsteps
        if steps:
            first_support = feet[_other(steps[0].side)]
            end = on_grid(t + first_double)
            add(t, end, midpoint(), first_support, DOUBLE,
                (float(midpoint()[2]), float(midpoint()[2])))
            t = end
        for j, step in enumerate(steps):
            support_side = _other(step.side)
            support_pose = feet[support_side]
            start = feet[step.side]
            distance = float(np.linalg.norm(step.pose[:2] - start[:2]))
            rise = apex_height(start, step.pose, step.swing_height) - min(start[2], step.pose[2])
            single = timing.single_support_for(distance, rise,
                                               peak_speed_factor(start, step.pose),
                                               level=is_level(start, step.pose))
            # the legs must reach the foot leaving and the foot landing: the crossing's
            # CoM stays as low as the lower of the two stances needs
            cap = min(reach.com_height_cap(start, support_pose),
                      reach.com_height_cap(support_pose, step.pose))
            end = on_grid(t + single)
            add(t, end, support_pose, support_pose,
                LEFT if support_side == "left" else RIGHT,
                (0.5 * float(support_pose[2] + start[2]),
                 0.5 * float(support_pose[2] + step.pose[2])), cap)
            self.swings.append(Swing(index=j, side=step.side, t_lift=t, t_land=end,
                                     start=start.copy(), end=step.pose.copy(),
                                     apex=step.swing_height))
            t = end
            feet[step.side] = step.pose.copy()
            if j + 1 < len(steps):
                target = feet[_other(steps[j + 1].side)]
                mean = 0.5 * float(support_pose[2] + step.pose[2])
                level = (is_level(start, step.pose) and is_level(support_pose, step.pose)
                         and is_level(feet[steps[j + 1].side], steps[j + 1].pose))
                double = timing.double_support_for(
                    float(np.linalg.norm(target[:3] - support_pose[:3])), level)
                end = on_grid(t + double)
                add(t, end, support_pose, target, DOUBLE, (mean, mean),
                    reach.com_height_cap(support_pose, step.pose))
                t = end
            else:
                mean = 0.5 * float(support_pose[2] + step.pose[2])
                end = on_grid(t + timing.final_double_support)
                add(t, end, support_pose, midpoint(), DOUBLE,
                    (mean, mean), reach.com_height_cap(support_pose, step.pose))
                t = end
        if not t0s:  # no footsteps: stand on the midpoint
            add(0.0, 0.0, midpoint(), midpoint(), DOUBLE)
        self.duration = t  # [s] end of the final double support
        self._t0 = np.asarray(t0s)
        self._t1 = np.asarray(t1s)
        self._c0 = np.asarray(c0s)
        self._c1 = np.asarray(c1s)
        self._support = np.asarray(supports, dtype=np.int64)
        self._z0 = np.asarray(z0s)
        self._z1 = np.asarray(z1s)
        self._cap = np.asarray(caps)
        self._swings_by_side = {
            side: [s for s in self.swings if s.side == side] for side in ("left", "right")}
        self._lift_times = {side: [s.t_lift for s in swings]
                            for side, swings in self._swings_by_side.items()}

    def _segment(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        idx = np.searchsorted(self._t1, times, side="right")
        idx = np.minimum(idx, len(self._t1) - 1)
        span = self._t1[idx] - self._t0[idx]
        alpha = np.where(span > 0.0, (times - self._t0[idx]) / np.where(span > 0, span, 1.0),
                         1.0)
        return idx, np.clip(alpha, 0.0, 1.0)

    def zmp_centres(self, times: np.ndarray) -> np.ndarray:
        """Box centres [len(times), 3] at the given plan times [s] (Fig. 4.5)."""
        idx, alpha = self._segment(np.asarray(times, dtype=np.float64))
        if self.timing.zmp_slide == "smooth":
            # the box comes to rest on the support foot before lift-off: a linear slide
            # leaves the ZMP, which trails the moving box, a few mm outside the support box
            # at the last tick of the double support, where the QP is then infeasible
            alpha = alpha * alpha * (3.0 - 2.0 * alpha)
        return self._c0[idx] + alpha[:, None] * (self._c1[idx] - self._c0[idx])

    def stance_mean_heights(self, times: np.ndarray) -> np.ndarray:
        """Mean height [m] of the two footholds in use, at the given times.

        Over a single support the swing foot's height slides from its lift-off
        to its landing height.
        """
        idx, alpha = self._segment(np.asarray(times, dtype=np.float64))
        return self._z0[idx] + alpha * (self._z1[idx] - self._z0[idx])

    def com_height_caps(self, times: np.ndarray) -> np.ndarray:
        """Highest CoM height [m] at which the legs reach the phase's footholds (inf: any)."""
        idx, _ = self._segment(np.asarray(times, dtype=np.float64))
        return self._cap[idx]

    def support(self, t: float) -> int:
        """Support code at plan time ``t``: 0 double, 1 left, 2 right."""
        idx = int(np.searchsorted(self._t1, t, side="right"))
        if idx >= len(self._t1):
            return DOUBLE
        if t < self._t0[0]:
            return DOUBLE
        return int(self._support[idx])

    def active_swing(self, t: float) -> Swing | None:
        """The swing in progress at ``t`` (lift-off <= t < touch-down), if any."""
        for side in ("left", "right"):
            swing = self._last_swing(side, t)
            if swing is not None and swing.t_lift <= t < swing.t_land:
                return swing
        return None

    def _last_swing(self, side: str, t: float) -> Swing | None:
        k = bisect.bisect_right(self._lift_times[side], t) - 1
        return self._swings_by_side[side][k] if k >= 0 else None

    def foot(self, side: str, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Planned (pose (4,), velocity (4,)) of foot ``side`` at ``t``.

        Velocity is in [m/s, rad/s]. During a swing the pose is exactly
        runtime.swing.swing_path at s = (t - t_lift) / t_SS.
        """
        swing = self._last_swing(side, t)
        if swing is None:
            return self.plan.start_pose(side).copy(), np.zeros(4)
        if t >= swing.t_land:
            return swing.end.copy(), np.zeros(4)
        duration = swing.t_land - swing.t_lift
        s = (t - swing.t_lift) / duration
        pose = swing_path(swing.start, swing.end, swing.apex, [s])[0]
        velocity = swing_velocity(swing.start, swing.end, swing.apex, [s])[0] / duration
        return pose, velocity

    def landings(self) -> list[Swing]:
        """Every swing in execution order (touch-down time and planned pose)."""
        return list(self.swings)
