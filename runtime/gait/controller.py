"""Walking controller: gait generator (MPC + swing feet) feeding the kinematic controller.

One :meth:`WalkingController.tick` per control period turns the robot's
sensor state into joint position targets (DESIGN 3: read state, one MPC step,
IK, command). It uses the encoders only at the start, to initialise the
kinematic controller's configuration; afterwards it tracks the planned CoM
and feet open loop, as the thesis does. It never reads simulator ground truth.

Phases: ``prepare`` (the CoM moves smoothly from the standing posture to the
MPC's start state above the stance midpoint), ``walk`` (the plan), ``done``
(the CoM has settled over the final stance; targets are held).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from runtime.config import param
from runtime.gait.generator import GaitGenerator, GaitReference
from runtime.gait.params import GaitParams
from runtime.gait.plan import FootstepPlan
from runtime.kinematics.ik import KinematicsParams, WholeBodyIk


@dataclass(frozen=True)
class ControllerParams:
    """Gait + kinematics + the start-up phase."""

    gait: GaitParams = param(default_factory=GaitParams)
    kinematics: KinematicsParams = param(default_factory=KinematicsParams)
    prepare_time: float = param(1.0, unit="s", ge=0.0,
                                doc="(ours) time to lower the CoM to the MPC start height")
    settle_time: float = param(0.5, unit="s", ge=0.0,
                               doc="(ours) time after the plan's end before reporting done")
    servo_gain: float = param(
        1.0, ge=0.0, le=5.0,
        doc="(ours) encoder feedback: command q_ik + gain (q_ik - q_measured), which divides "
            "the position servos' sag under load by (1 + gain); 0 = pure open loop")
    servo_boost_max: float = param(0.15, unit="rad", ge=0.0,
                                   doc="(ours) largest correction the feedback may add")


def _smooth(u: float) -> float:
    u = min(max(u, 0.0), 1.0)
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


@dataclass(frozen=True)
class TickOutput:
    """One control period's result."""

    joint_targets: np.ndarray  # [rad] URDF joint order
    reference: GaitReference | None  # None during the prepare phase
    phase: str  # "prepare" | "walk" | "done"
    com_target: np.ndarray  # [m] CoM sent to the IK
    left_target: np.ndarray  # (4,) sole pose sent to the IK
    right_target: np.ndarray  # (4,)


class WalkingController:
    """Plan in, joint targets out, 100 Hz.

    Args:
        plan: Start stance and footsteps (world frame of the plan).
        params: Controller parameters.
        joint_positions: Encoder angles [rad] at start, URDF joint order.
        stance_midpoint: (x, y, z, yaw) of the start sole midpoint; default the plan's.
    """

    def __init__(self, plan: FootstepPlan, params: ControllerParams,
                 joint_positions: np.ndarray,
                 stance_midpoint: np.ndarray | None = None) -> None:
        self.params = params
        self.plan = plan
        dt = params.gait.timing.control_period
        if stance_midpoint is None:
            mid = 0.5 * (plan.start_left + plan.start_right)
            mid[3] = plan.start_left[3] + 0.5 * math.remainder(
                float(plan.start_right[3] - plan.start_left[3]), 2 * math.pi)
            stance_midpoint = mid
        self.ik = WholeBodyIk(params.kinematics, joint_positions, stance_midpoint, dt)
        self.generator = GaitGenerator(plan, params.gait)
        self.dt = dt
        self.ticks = 0
        self._com_start = self.ik.com()
        self._com_goal = self.generator.mpc.state.com
        self._prepare_ticks = round(params.prepare_time / dt)
        self._done_after = self.generator.schedule.duration + params.settle_time
        self.last: TickOutput | None = None

    @property
    def walk_time(self) -> float:
        """Plan time [s] (negative during the prepare phase)."""
        return self.generator.time if self.ticks > self._prepare_ticks else (
            (self.ticks - self._prepare_ticks) * self.dt)

    @property
    def finished(self) -> bool:
        """Whether the plan is executed and the settle time passed."""
        return self.ticks > self._prepare_ticks and self.generator.time >= self._done_after

    def tick(self, measured_joints: np.ndarray | None = None) -> TickOutput:
        """One control period: next references, IK, joint targets.

        Args:
            measured_joints: Encoder angles [rad] (URDF joint order) for the
                servo-sag feedback; None = open loop.
        """
        self.ticks += 1
        if self.ticks <= self._prepare_ticks:
            u = _smooth(self.ticks / max(self._prepare_ticks, 1))
            com = self._com_start + u * (self._com_goal - self._com_start)
            left, right = self.plan.start_left, self.plan.start_right
            reference = None
            phase = "prepare"
        else:
            reference = self.generator.tick()
            com, left, right = reference.com, reference.left_foot, reference.right_foot
            phase = "done" if self.finished else "walk"
        targets = self.ik.solve(com, left, right)
        if measured_joints is not None and self.params.servo_gain > 0.0:
            measured = np.asarray(measured_joints, dtype=np.float64)
            if measured.shape == targets.shape and np.all(np.isfinite(measured)):
                boost = self.params.servo_gain * (targets - measured)
                limit = self.params.servo_boost_max
                targets = targets + np.clip(boost, -limit, limit)
        if not np.all(np.isfinite(targets)):  # never command NaN: hold the last targets
            targets = (self.last.joint_targets if self.last is not None
                       else self.ik.joint_positions())
        self.last = TickOutput(joint_targets=targets, reference=reference, phase=phase,
                               com_target=np.asarray(com).copy(),
                               left_target=np.asarray(left).copy(),
                               right_target=np.asarray(right).copy())
        return self.last
