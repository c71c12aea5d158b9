"""The on-board gait daemon: footstep plan -> VH-IS-MPC -> swing + IK -> joint targets.

The control loop is driven by the robot's sensor cycle, as NAO's motion
process is driven by its 100 Hz sensor packets: each RobotState triggers one
tick (newest state only; an older one still queued is skipped and counted),
one MPC step, IK, and one JointCommand carrying the same tick number. In the
simulator's lockstep clock that command is what advances time; in the live
clock the simulator keeps its own pace. A tick longer than the control
period is counted as an overrun and reported in the heartbeat.

A plan is executed only after it passed the robot's own check
(``runtime.gait.acceptance.validate_plan``: start stance, step reach, timing,
and that the swing samples are those of the shared swing function the gait
will execute), answered by a
PlanAck either way, with the reason of a refusal; a plan that does not even
decode (NaN, more footsteps than the protocol allows) is refused by its
``plan_id`` when one can be read. Validation runs on its own thread (a
1024-step plan takes ~80 ms, eight control periods), never inside a tick.
Without a plan the daemon holds the standing posture.

Faults: when the planner's liveliness token goes away mid-walk (the planner
died, or the link to it is cut) the robot finishes the step in progress and
stops in double support, as on a cancel. A robot state that is not this
robot's (other joints) is refused and counted, never a fatal error; the
watchdog is fed only while the control loop and the validation thread make
progress. A control loop that stalled mid-walk is failed and the robot held
where its driver's safe posture left it (``runtime.daemons.gait_stall``).

Plans for the goal being walked, from a stance still ahead, are joined without
stopping (``runtime.daemons.gait_switching``); any other plan while walking is
refused as busy.

The parts: the configuration (``gait_config``), what is taken in
(``gait_intake``), plan switches (``gait_switching``), the reports
(``gait_reports``), the stall recovery (``gait_stall``); the plan checks are
``runtime.gait.acceptance`` and where a replan joins ``runtime.gait.continuation``.
"""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np

from protocol import (
    Cancel,
    Envelope,
    ExecutionState,
    ExecutionStatus,
    FootstepPlan,
    GaitState,
    JointCommand,
    PlanAck,
    ProtocolError,
    RobotState,
    decode_envelope,
)
from protocol.messages import BasePose
from runtime.daemons.base import BusDaemon
from runtime.daemons.counters import SharedCounters
from runtime.daemons.gait_config import GaitDaemonConfig
from runtime.daemons.gait_intake import check_robot_state, plan_id_of
from runtime.daemons.gait_reports import LOG_EVERY, GaitReports
from runtime.daemons.gait_restart import ROBOT_RESTART_TICKS, RobotRestart
from runtime.daemons.gait_stall import StallRecovery
from runtime.daemons.gait_switching import PlanSwitching
from runtime.daemons.queues import DropOldestQueue
from runtime.estimation import BaseEstimator, LegKinematics
from runtime.footsteps import FootstepPlan as GaitPlan
from runtime.gait.acceptance import PlanRefused, check_start, validate_plan
from runtime.gait.balance import HeadingDrift
from runtime.gait.continuation import continuation_index, plan_stances
from runtime.gait.controller import WalkingController
from runtime.gait.plan import stance_midpoint
from runtime.gait.ready import ReadyPosture
from runtime.kinematics.ik import WholeBodyIk, urdf_joint_order
from runtime.kinematics.ik import preload as ik_preload

IDLE_BEAT_S = 0.1  # [s] longest the validation thread goes without reporting progress
VALIDATION_STALL_S = 2.0  # [s] validating one plan (<= 0.1 s at 1024 steps) past this: hung

class GaitDaemon(PlanSwitching, StallRecovery, RobotRestart, GaitReports, BusDaemon):
    """RobotState in, JointCommand out, one tick per sensor cycle."""

    def __init__(self, config: GaitDaemonConfig, **kwargs: Any) -> None:
        super().__init__("gait", config.bus, **kwargs)
        self.config = config
        params = config.controller
        self.dt = params.gait.timing.control_period
        start = np.asarray(config.start, dtype=np.float64)
        self.stance_midpoint = start
        self.left: np.ndarray | None = None  # (4,) the robot's own estimate of its feet
        self.right: np.ndarray | None = None
        # the URDF's joints: a robot state naming others is refused (check_robot_state)
        self.joint_names: list[str] = urdf_joint_order(config.controller.kinematics.urdf)[0]
        self.hold: np.ndarray | None = None  # standing targets without a plan
        self.ready: ReadyPosture | None = None  # the walk-ready crouch under way
        self.controller: WalkingController | None = None
        ik_preload(config.controller.kinematics.urdf)  # no URDF parse inside the loop
        self.heading_drift = HeadingDrift()
        self.plan: FootstepPlan | None = None  # the plan whose step is under way (reported)
        # the plans joined into the one executing: (plan, index of its first step there)
        self._segments: list[tuple[FootstepPlan, int]] = []
        # for the validation thread: the executing plan's stances, sides, goal, progress
        self._running: tuple[int, str, np.ndarray, list[str]] | None = None
        self._progress = -1
        self._splices = 0
        self.exec_state = ExecutionState.IDLE
        self.detail = ""
        # received plans wait for the validation thread; validated ones for the loop
        self.plans: DropOldestQueue[FootstepPlan] = DropOldestQueue(4)
        # (plan, its gait plan, the feet it was checked against, the step it continues
        # the executing plan from or -1, the executing plan's version then)
        self.validated: DropOldestQueue[tuple[FootstepPlan, GaitPlan, np.ndarray, int, int]] = (
            DropOldestQueue(1))
        self.cancels: DropOldestQueue[Cancel] = DropOldestQueue(4)
        self._feet_lock = threading.Lock()  # the loop's feet and state, read by validation
        # updated from the control loop, the validation thread and the Zenoh callbacks
        self.stats = SharedCounters(("ticks", "overruns", "skipped_states", "plans_accepted",
                                     "plans_refused", "plans_superseded", "tick_us_max",
                                     "state_timeouts", "states_refused", "cancels_dropped",
                                     "planner_lost_stops", "estimates_refused",
                                     "plan_switches", "control_stalls",
                                     "robot_restarts", "estimates_reseated"))
        self.estimator: BaseEstimator | None = None  # from the first robot state on
        self._estimated_tick = -1
        self._validation_thread: threading.Thread | None = None
        self._planner_alive = False
        self._liveliness_sub: Any = None
        self._tick_us: list[int] = []
        self._last_status = 0.0
        self._last_gait_state = -1e9
        self._state_seen = 0
        self._cancelled = False
        self._state_lost = False  # no robot state for state_timeout_s while walking
        self._commanded_tick: int | None = None  # robot tick the last command answered
        self._last_state_tick: int | None = None  # the newest robot state's tick
        # after a stall: the robot tick the joints came to rest, and where they were then
        self._still_since: tuple[int, np.ndarray] | None = None
        # after a stall: the feet as the walk had them, and the support then (0, 1 left, 2)
        self._stall_feet: tuple[np.ndarray, np.ndarray, int] | None = None
        self._settling = False  # after a stall: no command until the joints are still
        self._last_reported: tuple[ExecutionState, int] = (ExecutionState.IDLE, -2)

    # --- bus -------------------------------------------------------------
    def setup_bus(self) -> None:
        """Declare the command/status publishers and the state/plan subscribers."""
        b = self.b
        self.command_pub = b.publisher(self.keys.joint_command, JointCommand, express=True)
        self.status_pub = b.publisher(self.keys.execution_status, ExecutionStatus)
        self.gait_pub = b.publisher(self.keys.gait_state, GaitState)
        self.base_pose_pub = b.publisher(self.keys.base_pose, BasePose)
        self.ack_pub = b.publisher(self.keys.plan_ack, PlanAck)
        self.robot_state = b.latest(self.keys.robot_state, RobotState)
        # plans are decoded here, not by the bus: an undecodable one is still answered
        self._plan_sub = self.session.declare_subscriber(self.keys.plan, self._on_plan_sample)
        b.subscribe(self.keys.cancel, Cancel, self._on_cancel)
        if self.config.stop_when_planner_lost:
            self._liveliness_sub = self.session.liveliness().declare_subscriber(
                self.keys.liveliness("planner"), self._on_planner_liveliness, history=True)
        self.watch("validation")
        self._validation_thread = threading.Thread(target=self._validation_loop,
                                                   name="validation", daemon=True)
        self._validation_thread.start()

    def teardown_bus(self) -> None:
        """Stop the validation thread and release the raw subscribers."""
        if self._validation_thread is not None:
            self._validation_thread.join(min(0.5, self.stop_time_left()))
        for entity in (self._liveliness_sub, getattr(self, "_plan_sub", None)):
            if entity is not None:
                try:
                    entity.undeclare()
                except Exception:  # the session already dropped it
                    self.log.debug("subscriber already gone")

    def _refuse(self, plan_id: str, reason: str, kind: str) -> None:
        """Answer a plan with a refusal and count it (any thread)."""
        count = self.stats.add("plans_refused")
        if kind != "busy":
            self.reject(f"plan_{kind}")
        if count == 1 or count % LOG_EVERY == 0:
            self.log.warning("plan %s refused (%d so far): %s", plan_id or "?", count, reason)
        if plan_id:
            self.ack_pub.put(PlanAck(plan_id=plan_id, accepted=False, reason=reason[:1024]))

    def _on_plan_sample(self, sample: Any) -> None:
        try:
            payload = sample.payload.to_bytes()
            try:
                _envelope, plan = decode_envelope(payload)
            except ProtocolError as exc:
                self._refuse(plan_id_of(payload), f"invalid plan: {exc}", "invalid")
                return
            if not isinstance(plan, FootstepPlan):
                self._refuse("", f"not a plan: {type(plan).__name__}", "wrong_type")
                return
            self.b.counters[f"received.{plan.TYPE}"] += 1
            evicted = self.plans.put(plan)
            if evicted is not None:
                self.stats.add("plans_superseded")
                self._refuse(evicted.plan_id, "superseded: newer plans queued", "busy")
        except Exception:  # a daemon never dies of a message
            self.b.counters["callback_errors"] += 1
            self.log.exception("error handling a plan sample")

    def _on_cancel(self, _envelope: Envelope, cancel: Cancel) -> None:
        if self.cancels.put(cancel) is not None:
            self.stats.add("cancels_dropped")

    def _on_planner_liveliness(self, sample: Any) -> None:
        import zenoh

        try:
            alive = sample.kind == zenoh.SampleKind.PUT
        except Exception:
            return
        was_alive, self._planner_alive = self._planner_alive, alive
        if was_alive and not alive:
            self.log.warning("the planner's liveliness token is gone")
            self.cancels.put(Cancel(reason="planner lost"))

    def _validation_loop(self) -> None:
        """Validate queued plans against a snapshot of the robot's feet, off the control loop."""
        while not self.stop_event.is_set():
            self.alive("validation")
            plan = self.plans.get(IDLE_BEAT_S)
            if plan is None:
                continue
            with self._feet_lock:
                left, right, state = self.left, self.right, self.exec_state
                running, progress = self._running, self._progress
            keep, version = -1, -1
            try:
                if state == ExecutionState.EXECUTING:
                    # a plan for the goal being walked, from a stance still ahead: a replan
                    keep = self._joins(plan, running, progress)
                    if keep < 0:
                        raise PlanRefused("busy: executing another plan" if plan.goal_id !=
                                          (running[1] if running else "") else
                                          "busy: too late, or from no stance still ahead")
                    assert running is not None
                    version = running[0]
                    stance = running[2][keep]
                    left, right = stance[:4], stance[4:]
                if state == ExecutionState.FALLEN:
                    raise PlanRefused("the robot has fallen")
                if left is None or right is None:
                    raise PlanRefused("no robot state yet: where the feet are is unknown")
                with self.busy("validation", VALIDATION_STALL_S):
                    gait_plan = validate_plan(plan, left, right, self.config.limits,
                                              self.config.controller.gait.timing)
                    if state != ExecutionState.EXECUTING:  # a walk that starts from rest
                        check_start(gait_plan, self.config.controller.gait)
            except PlanRefused as exc:
                busy = str(exc).startswith("busy")
                self._refuse(plan.plan_id, str(exc), "busy" if busy else "infeasible")
                continue
            except Exception as exc:  # a check that failed on input it did not foresee
                self.log.exception("plan %s: validation failed", plan.plan_id)
                self._refuse(plan.plan_id, f"invalid plan: {exc}"[:300], "infeasible")
                continue
            feet = np.concatenate([left, right])
            evicted = self.validated.put((plan, gait_plan, feet, keep, version))
            if evicted is not None:
                self.stats.add("plans_superseded")
                self._refuse(evicted[0].plan_id, "superseded: newer plans queued", "busy")

    def counters(self) -> dict[str, int]:
        """Bus counters plus the control loop's."""
        out = super().counters()
        out.update(self.stats.snapshot())
        if self._tick_us:
            out["tick_us_p99"] = int(np.percentile(self._tick_us[-1000:], 99))
        return out

    # --- loop ------------------------------------------------------------
    def step(self) -> None:
        """Wait for the next RobotState and run one control tick on it."""
        if not self.robot_state.wait(0.1):
            if self.exec_state == ExecutionState.EXECUTING and not self._state_lost and (
                    time.monotonic() - self.robot_state.received_at > self.config.state_timeout_s):
                self._on_state_lost()
            return
        self._state_lost = False
        received = self.robot_state.received
        state = self.robot_state.take()
        if state is None:
            return
        self.stats.add("skipped_states", max(0, received - self._state_seen - 1))
        self._state_seen = received
        problem = check_robot_state(state, self.joint_names)
        if problem:
            count = self.stats.add("states_refused")
            self.reject("robot_state")
            if count == 1 or count % LOG_EVERY == 0:
                self.log.warning("robot state refused (%d so far): %s", count, problem)
            return
        if self._last_state_tick is not None and (
                state.tick + ROBOT_RESTART_TICKS < self._last_state_tick):
            self._on_robot_restart(state)
        self._last_state_tick = state.tick
        started = time.perf_counter()
        self.tick(state)
        elapsed_us = int((time.perf_counter() - started) * 1e6)
        self._tick_us.append(elapsed_us)
        if len(self._tick_us) > 5000:
            del self._tick_us[:1000]
        self.stats.raise_to("tick_us_max", elapsed_us)
        if elapsed_us > self.dt * 1e6:
            self.stats.add("overruns")

    def _init_from_state(self, state: RobotState) -> None:
        params = self.config.controller
        ik = WholeBodyIk(params.kinematics, state.joint_positions, self.stance_midpoint,
                         self.dt)
        with self._feet_lock:
            self.left, self.right = ik.sole_pose("left"), ik.sole_pose("right")
        self.hold = np.asarray(state.joint_positions, dtype=np.float64).copy()
        # the base pose estimate starts on the same stance, from the same kinematics
        self.estimator = BaseEstimator(LegKinematics(ik.model, ik.joint_q_index),
                                       self.config.estimator)
        self.estimator.start(state.joint_positions, state.imu_orientation, self.left,
                             self.right, state.left_fsr, state.right_fsr)
        self._estimated_tick = state.tick
        self.ready = None
        if self.config.ready_posture:
            self.ready = ReadyPosture(params, state.joint_positions,
                                      stance_midpoint(self.left, self.right), self.left,
                                      self.right)
        self.log.info("standing at left %s right %s", np.round(self.left, 3),
                      np.round(self.right, 3))

    def tick(self, state: RobotState) -> None:
        """One control period on the newest robot state."""
        if self.hold is None:
            self._init_from_state(state)
        assert self.hold is not None and self.left is not None and self.right is not None
        self.stats.add("ticks")
        last = self._commanded_tick
        gap_s = 0.0 if last is None else (state.tick - last) * self.dt  # [s] robot time
        if self.exec_state == ExecutionState.EXECUTING and gap_s > self.config.command_gap_s:
            self._on_stalled(gap_s)
        if self._settling and not self._settled(state):
            self._estimate_base(state)
            self._publish_gait_state(state, None)
            self._publish_status()
            return
        if state.fallen and self.exec_state != ExecutionState.FALLEN:
            self._finish(ExecutionState.FALLEN, "the robot reports a fall")
        self._handle_requests(state)
        if (self.ready is not None and self.controller is None
                and self.exec_state not in (ExecutionState.EXECUTING, ExecutionState.FALLEN)):
            self.hold = self.ready.tick()  # bending to the walking height, soles fixed
            if self.ready.done:
                self.ready = None
                self.log.info("ready: the CoM at the walking height")
        targets = self.hold
        reference = None
        if self.exec_state != ExecutionState.EXECUTING:
            self.heading_drift.add(self.stats["ticks"] * self.dt, state.imu_orientation)
        else:
            self.heading_drift.clear()  # the feet move: only a standing robot tells the drift
        if self.controller is not None and self.exec_state == ExecutionState.EXECUTING:
            self._follow_segments()
            out = self.controller.tick(state.joint_positions, state.imu_orientation,
                                       state.left_fsr, state.right_fsr,
                                       state.imu_angular_velocity)
            targets = out.joint_targets
            reference = out.reference
            if self.controller.finished:
                self.hold = targets.copy()
                # the controller's estimate includes the touch-down corrections
                with self._feet_lock:
                    self.left, self.right = self.controller.foot_estimates()
                if self._cancelled:
                    self._finish(ExecutionState.STOPPED, self.detail)
                else:
                    self._finish(ExecutionState.DONE, "")
        if self.controller is not None and self._segments:
            self._follow_segments()  # the step under way after this tick: the plan reported
        if self.exec_state != ExecutionState.FALLEN:
            self.command_pub.put(JointCommand(tick=self.stats["ticks"],
                                              joint_names=self.joint_names, positions=targets))
            self._commanded_tick = state.tick
        self._estimate_base(state)
        self._publish_gait_state(state, reference)
        self._publish_status()

    def _handle_requests(self, state: RobotState) -> None:
        for cancel in self.cancels.drain():
            running = {plan.plan_id for plan, _ in self._segments}
            if cancel.plan_id and cancel.plan_id not in running:
                continue  # a cancel for another plan (SPEC 6.2.5)
            if self.exec_state == ExecutionState.EXECUTING and self.controller is not None:
                kept = self.controller.stop_after(self.controller.current_step())
                self.detail = f"cancelled ({cancel.reason}): stopping after step {kept - 1}"
                self.log.info("cancel: %s; %d steps kept", cancel.reason, kept)
                self._cancelled = True
                if cancel.reason == "planner lost":
                    self.stats.add("planner_lost_stops")
        for plan, gait_plan, feet, keep, version in self.validated.drain():
            if keep >= 0:
                self._switch(plan, gait_plan, keep, version)
            else:
                self._consider(plan, gait_plan, feet, state)

    def _consider(self, plan: FootstepPlan, gait_plan: GaitPlan, feet: np.ndarray,
                  state: RobotState) -> None:
        """Start a validated plan if the robot is still where it was validated against."""
        assert self.left is not None and self.right is not None
        if self.exec_state == ExecutionState.EXECUTING:
            self._refuse(plan.plan_id, "busy: executing another plan", "busy")
            return
        if self.exec_state == ExecutionState.FALLEN:
            self._refuse(plan.plan_id, "the robot has fallen", "busy")
            return
        if self._settling:
            self._refuse(plan.plan_id, "busy: the robot comes to rest after a stall", "busy")
            return
        if not np.array_equal(feet, np.concatenate([self.left, self.right])):
            self._refuse(plan.plan_id, "busy: the feet moved while the plan was validated",
                         "busy")
            return
        mid = stance_midpoint(self.left, self.right)
        # the controller goes on from the joints as commanded, not as measured, so its first
        # command continues the last one (standing, the two differ by encoder quantisation
        # and the position loops' error, up to 3e-4 rad). In-process replays of 4 stored
        # plans from the walk-ready posture: worst landing 5.9 mm from the command, 7.1 mm
        # from the measured joints; over 18 plans it lands as the upright start did (4.3
        # against 4.4 mm, mean), a difference within the replays' run-to-run spread
        start_joints = self.hold if self.hold is not None else state.joint_positions
        self.controller = WalkingController(gait_plan, self.config.controller,
                                            start_joints, mid,
                                            heading_rate=self.heading_drift.rate())
        self.ready = None  # the controller's prepare phase takes the CoM the rest of the way
        self.plan = plan
        self._segments = [(plan, 0)]
        self._progress = -1
        self._publish_running()
        self._cancelled = False
        with self._feet_lock:
            self.exec_state = ExecutionState.EXECUTING
        self.detail = ""
        self.stats.add("plans_accepted")
        self.ack_pub.put(PlanAck(plan_id=plan.plan_id, accepted=True))
        self.log.info("plan %s accepted: %d steps", plan.plan_id, len(plan.footsteps))
        self._last_status = 0.0

    def _on_state_lost(self) -> None:
        """No robot state for ``state_timeout_s`` mid-walk: stop after the step in progress.

        Without states there is no tick and no command (the robot holds the last
        targets). The walk is not dropped: once states arrive again (a starved
        simulator, a stalled link) the controller goes on from where it paused, lands
        the step in progress and stops in double support. Ending the walk here held a
        robot that might be on one foot and took the next plan from the stance
        before the walk.
        """
        self._state_lost = True
        self.stats.add("state_timeouts")
        if self.controller is None:
            return
        if self._cancelled:  # already stopping (a cancel, the planner lost): that stop holds
            self.log.warning("robot state stopped arriving while stopping: %s", self.detail)
            return
        kept = self.controller.stop_after(self.controller.current_step())
        self._cancelled = True
        self.detail = f"robot state stopped arriving: stopping after step {kept - 1}"
        self.log.warning("%s", self.detail)
        self._last_status = 0.0
        self._publish_status()

    def _finish(self, new_state: ExecutionState, detail: str) -> None:
        with self._feet_lock:
            self.exec_state = new_state
            self._running = None
        self.detail = detail
        if new_state != ExecutionState.DONE:
            if self.controller is not None and self.controller.last is not None:
                # hold where the walk left the joints (robot state lost, a fall): the
                # standing targets from before the walk would pull the feet back to its start
                self.hold = self.controller.last.joint_targets.copy()
            self.controller = None
        self.log.info("execution %s %s", new_state, detail)
        self._last_status = 0.0



__all__ = ["GaitDaemon", "GaitDaemonConfig", "check_robot_state", "continuation_index",
           "plan_id_of", "plan_stances"]
