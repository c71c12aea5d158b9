"""Whether the robot accepts a received footstep plan (the robot's own check).

A robot never executes an unvalidated plan. :func:`validate_plan` is the
robot's own check of a protocol plan against where its feet are and what it
can walk: the start stance, the step timing the gait runs, the capability
contract (``runtime.capability``, the same file the planner plans with), the
swing apex, and that the swing samples are those of the shared swing function
(``runtime.swing.swing_path``) the gait will execute. :func:`check_start` then
runs the MPC alone over the plan's start: a start whose QPs are infeasible is
never recovered, so such a plan is refused rather than begun. Both are pure:
the gait daemon calls them off its control loop and answers a refusal with
its reason.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from protocol import FootstepPlan
from runtime.angles import wrap_angle
from runtime.capability import Capability, check_plan, load_capability, resolve
from runtime.config import param
from runtime.footsteps import FootstepPlan as GaitPlan
from runtime.footsteps_wire import pose_from_wire, stance_from_wire
from runtime.gait.generator import GaitGenerator
from runtime.gait.params import GaitParams
from runtime.gait.plan import gait_plan_from
from runtime.swing import swing_path


@dataclass
class PlanLimits:
    """What the robot accepts in a plan: its start, its swing, and the capability contract.

    Where a foot may land, how far one swing goes, steps up and down and the
    pairs of steps it cannot walk are the capability file's
    (``runtime.capability``, the same file the planner plans with).
    """

    start_tolerance: float = param(0.03, unit="m", gt=0.0,
                                   doc="plan start stance vs the robot's own feet")
    start_yaw_tolerance: float = param(0.10, unit="rad", gt=0.0)
    max_swing_height: float = param(0.12, unit="m", gt=0.0)
    swing_tolerance: float = param(0.002, unit="m", gt=0.0,
                                   doc="plan swing samples vs runtime.swing.swing_path")
    capability: str = param("capability.toml",
                            doc="the capability contract, relative to the project's config/ "
                                "folder (where the shipped gait.toml and planner.toml are)")

    def __post_init__(self) -> None:
        # read once, when the configuration is loaded: a bad file stops the daemon at
        # start (one-line error naming it), never inside the control loop
        self._capability = load_capability(resolve(self.capability))

    @property
    def contract(self) -> Capability:
        """The capability contract in force."""
        return self._capability


class PhaseTiming(Protocol):
    """The phases of a step the gait runs (``TimingParams``; the capability's ``StepTiming``)."""

    @property
    def single_support(self) -> float:
        """t_SS [s]."""
        ...

    @property
    def double_support(self) -> float:
        """t_DS [s]."""
        ...


class PlanRefused(Exception):
    """A plan the robot will not execute; the message is the PlanAck reason."""


START_CHECK_AFTER_LIFT_S = 0.1  # [s] of the first single support the start check runs
START_FAILURES_TOLERATED = 3  # failed QPs in a start that can be made: one that cannot
#   fails from its first tick on and never recovers (a 0.3 s first double support with the
#   sliding box: 784 of 784 ticks); the thesis' 60 ms first input fails now and then at
#   the tick before a lift-off


def check_start(plan: GaitPlan, params: GaitParams) -> None:
    """The MPC can start ``plan`` from rest: its QPs are feasible up to just after lift-off.

    Runs the MPC alone (no robot) over the first double support and
    :data:`START_CHECK_AFTER_LIFT_S` of the first single support, a few
    milliseconds of computing.

    Raises:
        PlanRefused: When more than :data:`START_FAILURES_TOLERATED` QPs fail.
    """
    if not plan.footsteps:
        return
    generator = GaitGenerator(plan, params)
    end = generator.schedule.first_double_support_end + START_CHECK_AFTER_LIFT_S
    first_failure = None
    while generator.time < end - 1e-9:
        failures = generator.mpc.stats.failures
        t = generator.time
        generator.tick()
        if generator.mpc.stats.failures > failures and first_failure is None:
            first_failure = t
        if generator.mpc.stats.failures > START_FAILURES_TOLERATED:
            raise PlanRefused(
                f"start: the gait's MPC cannot start this plan ({generator.mpc.stats.failures} "
                f"infeasible QPs from t = {first_failure:.2f} s, "
                f"first double support {generator.schedule.first_double_support_end:.2f} s)")


def validate_plan(plan: FootstepPlan, left: np.ndarray, right: np.ndarray,
                  limits: PlanLimits, timing: PhaseTiming) -> GaitPlan:
    """Check a received plan against the robot's state and limits; return it for the gait.

    Args:
        plan: The plan as received (protocol message).
        left: Where the robot's left sole centre is, (x, y, z, yaw) [m, m, m, rad].
        right: Likewise for the right foot.
        limits: What the robot accepts.
        timing: The gait's step timing (``single_support``, ``double_support`` [s]).

    Raises:
        PlanRefused: With a one-line reason naming the step and the check.
    """
    start_left, start_right = stance_from_wire(plan.start)
    feet = {"left": start_left, "right": start_right}
    for side, own in (("left", left), ("right", right)):
        offset = float(np.linalg.norm(feet[side][:3] - own[:3]))
        if offset > limits.start_tolerance:
            raise PlanRefused(f"start.{side}: {offset * 100:.1f} cm from where the foot is")
        if abs(wrap_angle(float(feet[side][3] - own[3]))) > limits.start_yaw_tolerance:
            raise PlanRefused(f"start.{side}: yaw differs from the foot's")
    contract = limits.contract.timing
    for name, value, ours, agreed in (
            ("t_ss", plan.t_ss, timing.single_support, contract.single_support),
            ("t_ds", plan.t_ds, timing.double_support, contract.double_support)):
        if abs(value - ours) > 1e-6:
            # the planner stamps its plans with the capability's timing: say which file is off
            hint = ("" if abs(agreed - ours) <= 1e-6 else
                    f" (the capability's [timing] says {agreed} s: the gait's timing and the "
                    "capability file disagree)")
            raise PlanRefused(f"{name}: {value} s, the gait runs {ours} s{hint}")
    violations = check_plan(limits.contract, feet["left"], feet["right"], plan.footsteps)
    if violations:
        raise PlanRefused(str(violations[0]))
    for i, step in enumerate(plan.footsteps):
        side = str(step.side)
        target = pose_from_wire(step)
        where = f"footsteps[{i}]"
        if step.swing_height > limits.max_swing_height:
            raise PlanRefused(f"{where}: swing apex {step.swing_height:.3f} m too high")
        if len(step.swing) >= 2:
            expected = swing_path(feet[side], target, step.swing_height,
                                  np.linspace(0.0, 1.0, len(step.swing)))[:, :3]
            error = float(np.max(np.linalg.norm(expected - step.swing, axis=1)))
            if error > limits.swing_tolerance:
                raise PlanRefused(f"{where}: swing samples are {error * 1000:.1f} mm off the "
                                  "swing the gait executes")
        feet[side] = target
    return gait_plan_from(plan)
