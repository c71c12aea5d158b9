"""Walking controller: gait generator (MPC + swing feet) feeding the kinematic controller.

One :meth:`WalkingController.tick` per control period turns the robot's
sensor state into joint position targets (DESIGN 3: read state, one MPC step,
IK, command). The encoders initialise the kinematic controller's configuration;
after that the planned CoM is tracked, open loop as the thesis does or closed
through the balance feedback of :mod:`runtime.gait.stabilizer` (CoM and ZMP
estimated from the encoders, the inertial unit and the foot force sensors).
The feet on the ground are held where they are estimated to be, and each
swing starts from that estimate and ends exactly on the planned pose
(:mod:`runtime.gait.foot_estimate`). It never reads simulator ground truth.

The IS-MPC runs on its own model state (as the thesis does). Restarting its
QPs from the estimated CoM state instead (Scianca et al., T-RO 2020), by
blending 10 % of the gap per period, made all 15 of 15 stored stair walks fall
(``stairs sim replay``; 2 % fell at the 12th step of the one walk tried): with
stiff position-controlled joints the reference then follows the body's lag
instead of correcting it. The balance feedback acts on the IK's references
(:mod:`runtime.gait.stabilizer`) instead.

Phases: ``prepare`` (the CoM moves smoothly from the standing posture to the
MPC's start state above the stance midpoint), ``walk`` (the plan), ``done``
(the CoM has settled over the final stance; targets are held).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from runtime.config import load_config, param
from runtime.gait.balance import BalanceEstimate, BalanceEstimator, BalanceParams
from runtime.gait.foot_estimate import FootEstimator
from runtime.gait.generator import GaitGenerator, GaitReference
from runtime.gait.mpc import MpcState
from runtime.gait.params import SIMULATED_NAO_GAIT, GaitParams
from runtime.gait.plan import Footstep, FootstepPlan, align_heights
from runtime.gait.plan import stance_midpoint as stance_midpoint_of
from runtime.gait.schedule import GaitSchedule
from runtime.gait.stabilizer import Stabilizer, StabilizerOutput, StabilizerParams
from runtime.gait.toe_off import ToeOffParams, toe_off_steps, toe_pivot
from runtime.kinematics.ik import KinematicsParams, WholeBodyIk
from runtime.swing import smoothstep5


@dataclass(frozen=True)
class ControllerParams:
    """Gait + kinematics + the start-up phase."""

    gait: GaitParams = param(default_factory=GaitParams)
    kinematics: KinematicsParams = param(default_factory=KinematicsParams)
    balance: BalanceParams = param(default_factory=BalanceParams)
    stabilizer: StabilizerParams = param(default_factory=StabilizerParams)
    toe_off: ToeOffParams = param(default_factory=ToeOffParams)
    prepare_time: float = param(1.0, unit="s", ge=0.0,
                                doc="(ours) longest time to bring the CoM to the MPC start")
    prepare_speed: float = param(
        0.03, unit="m/s", gt=0.0,
        doc="(ours) mean CoM speed of the prepare phase: a robot already standing at the "
            "walking height (after a plan) starts at once; from NAO's upright standing "
            "posture (about 3 cm higher) it takes the whole prepare_time")
    settle_time: float = param(0.5, unit="s", ge=0.0,
                               doc="(ours) time after the plan's end before reporting done")
    foot_feedback: bool = param(
        True, doc="(ours) hold each foot on the ground where it is estimated to be (yaw from "
                  "IMU + encoders; pose at touch-down relative to the support foot from the "
                  "encoders) and start each swing from there; False = open loop as planned")
    level_tolerance: float = param(
        0.005, unit="m", ge=0.0,
        doc="(ours) footsteps this close to the start stance's height are on its level: "
            "their median offset (the map's, a few mm from depth) is taken out of the plan")
    reanchor_load_share: float = param(
        0.3, ge=0.0, le=1.0,
        doc="(ours) a landed foot is re-anchored from the encoders once it carries this "
            "share of the load in the double support after its touch-down (settled)")
    reanchor_speed: float = param(
        0.1, unit="m/s", gt=0.0,
        doc="(ours) rate at which a grounded foot's target moves to its re-anchored pose "
            "(1 mm per 10 ms period: never a jump)")
    reanchor_height: bool = param(
        False, doc="(ours) re-anchor the height too, once the foot is loaded, within "
                   "reanchor_max_height of the plan. Off: heights come from the plan, aligned "
                   "to the start stance (level_tolerance); measured, encoder heights of a "
                   "few tenths of a mm per step unbalance the double supports of long walks")
    reanchor_max_height: float = param(
        0.003, unit="m", ge=0.0,
        doc="(ours) largest height correction of a re-anchoring (the map-from-depth error "
            "the stack meets: the floor 2 mm high)")
    reanchor_max_shift: float = param(
        0.02, unit="m", gt=0.0,
        doc="(ours) a re-anchoring further than this from the plan is a bad reading: ignored")
    reanchor_max_turn: float = param(0.15, unit="rad", gt=0.0,
                                     doc="(ours) the same for the yaw")
    support_yaw_gain: float = param(
        0.1, ge=0.0, le=1.0,
        doc="(ours) with foot_feedback, share of the support foot's measured yaw change "
            "since lift-off (gyro-integrated torso yaw + encoders) taken into its estimate "
            "each period of a single support: a "
            "support foot that spins while the other swings (NAO's sole has little torsional "
            "grip) no longer turns the landing with it. 0 = only at lift-off and touch-down")


STOP_PREVIEW_S = 0.3  # [s] MPC roll-out that tells whether a stop can be made (0.01 s: 9 of
#   774 candidate stops of a flat walk judged wrongly near the boundary, 0.1 s: 3, 0.3 s: 0)
STOP_EXTRA_STEPS = 2  # most footsteps past the one in progress a stop may keep
STOP_FAILURES_TOLERATED = 3  # QP failures in a roll-out of a stop that can be made: a stop
#   that cannot fails every tick (30 of 30); walking plans fail one now and then near a
#   touch-down (a 6-step walk of 17 cm steps: 10 in 7.8 s), so do stops in them


SIMULATED_NAO = tuple(f"gait.{item}" for item in SIMULATED_NAO_GAIT)
"""ControllerParams overrides (``--set`` syntax) for the simulated NAO (robot_sim)."""


def simulated_nao_params(overrides: tuple[str, ...] = ()) -> ControllerParams:
    """Controller parameters for the simulated NAO: thesis defaults + :data:`SIMULATED_NAO`."""
    return load_config(ControllerParams, None, (*SIMULATED_NAO, *overrides))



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
        heading_rate: Drift [rad/s] of the inertial unit's heading, measured by the
            caller while the robot stood still for longer than the prepare phase (the
            gyro's yaw bias); default: fitted over the prepare phase.
    """

    def __init__(self, plan: FootstepPlan, params: ControllerParams,
                 joint_positions: np.ndarray,
                 stance_midpoint: np.ndarray | None = None,
                 heading_rate: float | None = None) -> None:
        self.params = params
        plan = align_heights(plan, params.level_tolerance)
        self.plan = plan
        dt = params.gait.timing.control_period
        if stance_midpoint is None:
            stance_midpoint = stance_midpoint_of(plan.start_left, plan.start_right)
        self.ik = WholeBodyIk(params.kinematics, joint_positions, stance_midpoint, dt)
        self.generator = GaitGenerator(plan, params.gait)
        self.balance = BalanceEstimator(self.ik.model, self.ik.joint_q_index, self.ik.frame, dt,
                                        params.balance)
        self.stabilizer = Stabilizer(params.stabilizer, params.gait.mpc.omega, dt)
        self.last_balance: BalanceEstimate | None = None
        self.last_correction: StabilizerOutput | None = None
        names = self.ik.joint_names
        self._ankle_index = {side: (names.index(f"{p}AnkleRoll"), names.index(f"{p}AnklePitch"))
                             for side, p in (("left", "L"), ("right", "R"))}
        self.dt = dt
        self.ticks = 0
        self._com_start = self.ik.com()
        self._com_goal = self.generator.mpc.state.com
        self._prepare_ticks = self._prepare_duration_ticks(heading_rate is not None)
        self._done_after = self.generator.schedule.duration + params.settle_time
        self.last: TickOutput | None = None
        self.feet = FootEstimator(params, plan, self.ik, dt, heading_rate, self._prepare_ticks)
        self._toe_off_plan: FootstepPlan | None = None
        self._toe_off_cache: frozenset[int] = frozenset()

    def _toe_off_steps(self) -> frozenset[int]:
        """Footsteps whose foot toes off (cached per plan: a stop or a splice replaces it)."""
        if self._toe_off_plan is not self.plan:
            self._toe_off_plan = self.plan
            self._toe_off_cache = toe_off_steps(self.plan, self.params.toe_off.behind)
        return self._toe_off_cache

    def _prepare_duration_ticks(self, heading_known: bool) -> int:
        """Prepare-phase length [periods]: the CoM's way to the MPC start at prepare_speed.

        Without a heading drift measured by the caller the whole prepare_time is
        kept: the drift is fitted over it.
        """
        p = self.params
        longest = round(p.prepare_time / self.dt)
        if not heading_known:
            return longest
        distance = float(np.linalg.norm(self._com_goal - self._com_start))  # [m]
        return min(longest, math.ceil(distance / p.prepare_speed / self.dt - 1e-9))

    @property
    def walk_time(self) -> float:
        """Plan time [s] (negative during the prepare phase)."""
        return self.generator.time if self.ticks > self._prepare_ticks else (
            (self.ticks - self._prepare_ticks) * self.dt)

    @property
    def finished(self) -> bool:
        """Whether the plan is executed and the settle time passed."""
        return self.ticks > self._prepare_ticks and self.generator.time >= self._done_after

    def foot_estimates(self) -> tuple[np.ndarray, np.ndarray]:
        """Where the controller believes the (left, right) soles are, (x, y, z, yaw).

        After a walk this is the start stance for the next plan: it includes the
        touch-down corrections from the encoders, not just the planned poses.
        """
        return self.feet.estimates()

    def current_step(self) -> int:
        """Index of the footstep in the air, or of the last one landed (-1 before any)."""
        t = self.generator.time
        swing = self.generator.schedule.active_swing(t) if self.ticks > self._prepare_ticks \
            else None
        if swing is not None:
            return swing.index
        landed = [s.index for s in self.generator.schedule.swings if s.t_land <= t]
        return landed[-1] if landed and self.ticks > self._prepare_ticks else -1

    def stop_after(self, last: int) -> int:
        """Stop after footstep ``last``, or the fewest footsteps after it the MPC can stop on.

        Cancel: the swing under way lands and the ZMP settles over the final
        stance. Late in a swing, or in the double support that shifts the
        weight onto the next support foot, the CoM already carries the
        momentum of the next step: its capture point is past what the ZMP box
        of the final stance can take, the MPC's QP is infeasible from the very
        next tick and stays so for about a second while the fallback's shifted
        inputs run out and the CoM drifts off (the robot fell). Each candidate
        stop is therefore rolled out with the MPC alone from the current state
        for :data:`STOP_PREVIEW_S`, and the first that the MPC can make is
        kept: the step in progress, else one more (else two more; if none can,
        the one whose QPs failed least). Returns the number of footsteps kept.
        """
        steps = self.plan.footsteps
        first = max(last + 1, 0)
        if first >= len(steps):
            return len(steps)
        best: tuple[int, int, GaitGenerator] | None = None  # (failures, keep, rolled out)
        for keep in range(first, min(first + STOP_EXTRA_STEPS, len(steps)) + 1):
            if keep == len(steps):  # the plan's own end: what the MPC previewed all along
                return len(steps)
            probe = self._stop_probe(keep)
            failures = probe.mpc.stats.failures
            if best is None or failures < best[0]:
                best = (failures, keep, probe)
            if failures <= STOP_FAILURES_TOLERATED:
                break
        assert best is not None
        _, keep, probe = best
        self.plan = probe.schedule.plan
        self.generator.schedule = probe.schedule
        self._done_after = self.generator.schedule.duration + self.params.settle_time
        return keep

    def splice(self, keep: int, footsteps: tuple[Footstep, ...]) -> None:
        """Continue the plan with ``footsteps`` in place of its footsteps from ``keep`` on.

        As :meth:`stop_after` cuts a plan, this continues it: the phases up to
        footstep ``keep``'s lift-off are unchanged (the caller joins where the new
        plan's start is a stance still ahead), and the ZMP preview and the schedule
        run on into the new footsteps without stopping. The new footsteps on the
        start stance's level are aligned to it as the whole plan was
        (:func:`~runtime.gait.plan.align_heights`).
        """
        old = self.plan
        if not 0 <= keep <= len(old.footsteps):
            raise ValueError(f"keep must be in [0, {len(old.footsteps)}], got {keep}")
        joined = FootstepPlan(start_left=old.start_left, start_right=old.start_right,
                              footsteps=old.footsteps[:keep] + tuple(footsteps))
        aligned = align_heights(joined, self.params.level_tolerance)
        self.plan = FootstepPlan(start_left=old.start_left, start_right=old.start_right,
                                 footsteps=old.footsteps[:keep] + aligned.footsteps[keep:])
        gait = self.params.gait
        self.generator.schedule = GaitSchedule(self.plan, gait.timing, gait.reach,
                                               0.5 * np.asarray(gait.mpc.shrunk_box()))
        self._done_after = self.generator.schedule.duration + self.params.settle_time

    def _stop_probe(self, keep: int) -> GaitGenerator:
        """The MPC alone on footsteps 0..keep-1, rolled out from now for STOP_PREVIEW_S.

        The roll-out ends early once more QPs failed than a stop that can be
        made fails (:data:`STOP_FAILURES_TOLERATED`): a stop that cannot be
        made fails from its first tick on, so it costs one tick.
        """
        plan = FootstepPlan(start_left=self.plan.start_left, start_right=self.plan.start_right,
                            footsteps=self.plan.footsteps[:keep])
        probe = GaitGenerator(plan, self.params.gait)
        probe.tick_index = self.generator.tick_index
        probe.mpc.state = MpcState(self.generator.mpc.state.values.copy())
        for _ in range(round(STOP_PREVIEW_S / self.dt)):
            probe.tick()
            if probe.mpc.stats.failures > STOP_FAILURES_TOLERATED:
                break
        return probe

    def tick(self, measured_joints: np.ndarray | None = None,
             imu_quaternion: np.ndarray | None = None,
             fsr_left: np.ndarray | None = None,
             fsr_right: np.ndarray | None = None,
             gyro: np.ndarray | None = None) -> TickOutput:
        """One control period: next references, IK, joint targets.

        Args:
            measured_joints: Encoder angles [rad] (URDF joint order).
            imu_quaternion: Torso orientation (x, y, z, w) from the inertial unit.
                Its yaw is used: integrating the 100 Hz gyro samples drifts by
                degrees per step in simulation (the body vibrates between samples).

            fsr_left: The left foot's four FSR forces [N] (FL, FR, RL, RR).
            fsr_right: The right foot's.
            gyro: Torso angular velocity [rad/s] in the IMU frame (ankle damping).

        Without the sensors (or with ``foot_feedback`` off, or with readings that
        are not finite) the feet are tracked open loop, exactly as planned; without
        the FSRs the balance feedback (:mod:`runtime.gait.stabilizer`) is off.
        """
        self.ticks += 1
        if self.ticks <= self._prepare_ticks:
            u = smoothstep5(self.ticks / max(self._prepare_ticks, 1))
            com = self._com_start + u * (self._com_goal - self._com_start)
            left, right = self.plan.start_left, self.plan.start_right
            reference = None
            phase = "prepare"
            if self.params.foot_feedback and _valid(measured_joints, imu_quaternion,
                                                    len(self.ik.joint_names)):
                # standing still: the inertial unit's heading drift is measured already
                self.feet.measure(np.asarray(measured_joints, dtype=np.float64),
                                  np.asarray(imu_quaternion, dtype=np.float64), self.ticks)
        else:
            reference = self.generator.tick()
            com = reference.com
            measured = None
            if self.params.foot_feedback and _valid(measured_joints, imu_quaternion,
                                                    len(self.ik.joint_names)):
                measured = self.feet.measure(np.asarray(measured_joints, dtype=np.float64),
                                             np.asarray(imu_quaternion, dtype=np.float64),
                                             self.ticks)
            left, right = self.feet.targets(reference, measured, self.generator.schedule,
                                            self.last_balance)
            phase = "done" if self.finished else "walk"
        contacts: tuple[str, ...] = ("left", "right")
        damping: StabilizerOutput | None = None  # this period's correction, if sensed
        if reference is not None:
            swing = self.generator.schedule.active_swing(reference.t)
            if swing is not None:
                contacts = ("right",) if swing.side == "left" else ("left",)
            sensed = _valid(measured_joints, imu_quaternion, len(self.ik.joint_names)) and \
                _valid_fsr(fsr_left) and _valid_fsr(fsr_right)
            if sensed:
                estimate = self.balance.update(
                    np.asarray(measured_joints, dtype=np.float64),
                    np.asarray(imu_quaternion, dtype=np.float64),
                    {"left": np.asarray(fsr_left), "right": np.asarray(fsr_right)},
                    {"left": left, "right": right})
                correction = self.stabilizer.update(
                    reference.com, reference.com_velocity, reference.zmp, left, right,
                    reference.support, estimate,
                    np.asarray(gyro, dtype=np.float64) if _valid_vector(gyro, 3) else None)
                com = np.asarray(com) + correction.com_offset
                left = left.copy()
                right = right.copy()
                left[2] += correction.foot_height["left"]
                right[2] += correction.foot_height["right"]
                self.last_balance = estimate
                self.last_correction = correction
                damping = correction
        pivot = (toe_pivot(self.generator.schedule, reference.t, self._toe_off_steps(),
                           self.params.toe_off) if reference is not None else None)
        targets = self.ik.solve(com, left, right, contacts=contacts, toe_pivot=pivot)
        if damping is not None and np.any(damping.ankle != 0.0):
            # ankle damping on the commands only: the IK keeps its own configuration
            targets = targets.copy()
            for side in contacts:
                roll, pitch = self._ankle_index[side]
                targets[roll] += damping.ankle[0]
                targets[pitch] += damping.ankle[1]
        if not np.all(np.isfinite(targets)):  # never command NaN: hold the last targets
            targets = (self.last.joint_targets if self.last is not None
                       else self.ik.joint_positions())
        self.last = TickOutput(joint_targets=targets, reference=reference, phase=phase,
                               com_target=np.asarray(com).copy(),
                               left_target=np.asarray(left).copy(),
                               right_target=np.asarray(right).copy())
        return self.last

def _valid(joints: np.ndarray | None, quaternion: np.ndarray | None, n: int) -> bool:
    """Sensor values usable for the estimates (a bad reading is skipped, never used)."""
    if joints is None or quaternion is None:
        return False
    j = np.asarray(joints, dtype=np.float64)
    q = np.asarray(quaternion, dtype=np.float64)
    return (j.shape == (n,) and q.shape == (4,) and bool(np.all(np.isfinite(j)))
            and bool(np.all(np.isfinite(q))) and float(np.linalg.norm(q)) > 0.5)



def _valid_vector(values: np.ndarray | None, size: int) -> bool:
    if values is None:
        return False
    v = np.asarray(values, dtype=np.float64)
    return v.shape == (size,) and bool(np.all(np.isfinite(v)))


def _valid_fsr(values: np.ndarray | None) -> bool:
    return _valid_vector(values, 4)


