"""The sim daemon: a simulated NAO and Xtion on the bus, where the real drivers would be.

Publishes ``RobotState`` every control period (100 Hz) and ``DepthFrame`` at the
camera rate on the keys of ``protocol.keys.Keys``; applies each ``JointCommand``.

Clocks:

* ``live`` (paced lockstep, :mod:`robot_sim.pacing`): the robot's clock
  advances one control period per JointCommand, never faster than the wall
  clock. A period starts at its due time if its command is there, when the
  command arrives if it is late (the real-time factor drops below 1 rather
  than the command being missed), and after ``live_command_wait_s`` past the
  due time without one on the held targets (as NAO's DCM holds them), which
  counts as missing. Late and missing commands, overruns (the simulator's own
  lag) and the real-time factor are in the heartbeat and in the referee's
  findings (``clock``). Frames are
  rendered in a child process (:mod:`robot_sim.render_worker`) so the physics
  loop never waits; a frame that falls due while the renderer is still busy is
  skipped and counted (``camera_skipped``): the frame rate is what the
  renderer manages.
* ``lockstep``: exactly one control period per JointCommand, in arrival order;
  deterministic, as fast as the CPU allows. Camera frames fall due on the
  simulated clock; each is rendered (in the child process, while physics
  goes on) from the state at its due time, and published before the next one
  is asked for. Until the first command
  arrives the current state is re-sent every ``lockstep_resend_s`` so a
  controller that joins late can start; once commands flow, only after
  ``lockstep_idle_resend_s`` of silence (a re-sent state may draw a second
  command for the same tick, so this is kept rare).

The published base pose and camera pose come from the robot's own estimate
(:mod:`robot_sim.estimator`: kinematics, IMU, leg odometry). A frame's
``capture_stamp_ns`` is the robot's clock at capture (``tick`` x control period,
the clock of ``RobotState.tick`` and the gait's ``BasePose.tick``), never the
host's wall clock: a consumer pairs it with the pose at that tick. The image itself
is rendered from where the simulated head really is: that is the world, not a
measurement. After a fall the daemon publishes ``fallen`` and stops stepping
(it keeps re-sending the final state until stopped).

The heartbeat says where the main loop's time went, per section
(:data:`LOOP_SECTIONS`: ``time_us.<section>`` wall, ``cpu_us.<section>`` the
loop's CPU; docs/performance.md).
"""

from __future__ import annotations

import collections
import json
import math
import os
import threading
import time
from typing import Any

import numpy as np

from protocol import DepthFrame, Envelope, JointCommand, MoveBox, RobotState
from protocol.errors import ConfigError, InputError
from robot_sim import model
from robot_sim.box_motion import (
    BoxMoveOrder,
    SceneMotion,
    ScriptedMove,
    check_order,
    moves_beside,
    parse_move_script,
)
from robot_sim.camera import CameraPose, XtionCamera
from robot_sim.command_loss import CommandLoss, DriverMode
from robot_sim.estimator import LegOdometry, matrix_quaternion
from robot_sim.judge import RunJudge
from robot_sim.nao import NaoSim
from robot_sim.pacing import PacedLockstep, PeriodKind
from robot_sim.render_worker import RenderRequest, RenderWorker
from robot_sim.section_clock import SectionClock
from robot_sim.sensor_reading import SensorReading
from robot_sim.sim_config import SimDaemonConfig, resolve_scenario
from runtime.daemons.base import BusDaemon

CONTACT_FORCE = 5.0  # [N] a foot whose FSRs carry this much is on the ground
MAX_QUEUED_COMMANDS = 10_000  # lockstep backlog bound (a runaway sender is dropped, counted)
RENDER_TIMEOUT_S = 60.0  # [s] lockstep: longest wait for one frame
DEPTH_SHM_FRAMES = 8  # depth frames in shared memory at once (subscribers hold 1-2 each)
# where the main loop's time goes: the heartbeat's time_us.<section> (wall), cpu_us.<section>
LOOP_SECTIONS = ("wait", "apply", "physics", "estimate", "publish_state", "judge", "camera")


def _unit(quat: np.ndarray) -> np.ndarray:
    out = np.asarray(quat, dtype=np.float64)
    return out / np.linalg.norm(out)


class SimDaemon(BusDaemon):
    """NAO + Xtion simulator serving the bus."""

    def __init__(self, config: SimDaemonConfig, base_dir: str = "", **kwargs: Any) -> None:
        """Validate the scenario before anything opens (a bad file is a one-line error)."""
        super().__init__("sim", config.bus, base_dir=base_dir, **kwargs)
        self.config = config
        if config.gui and not os.environ.get("DISPLAY"):
            raise ConfigError("needs a display (DISPLAY is not set)", field="gui")
        self.scenario = resolve_scenario(config.scenario, base_dir)
        self.scene = SceneMotion(self.scenario)  # the boxes, where they stand now
        self._scripts: list[ScriptedMove] = []
        try:  # the command line's scripts, else those written beside the scenario
            scripts = config.move_box or moves_beside(self.scenario.path)
        except InputError as exc:
            raise ConfigError(exc.detail, field=exc.field, source=exc.source) from None
        for text in scripts:
            try:
                script = parse_move_script(text)
                check_order(script.order, len(self.scenario.patches))  # a box of this world?
            except InputError as exc:
                raise ConfigError(f"{text!r}: {exc.detail}", field="move_box") from None
            self._scripts.append(script)
        self._box_orders: collections.deque[BoxMoveOrder] = collections.deque(maxlen=64)
        self.sim: NaoSim | None = None
        self.tick = 0  # control periods stepped since spawn
        self._commands: collections.deque[JointCommand] = collections.deque()
        self._command_lock = threading.Condition()
        self._latest_command: JointCommand | None = None
        self._latest_arrival: float | None = None  # [s] monotonic arrival of that command
        self.pacer = PacedLockstep(config.physics.control_period, config.live_command_wait_s,
                                   config.live_jitter_s)
        self._targets = model.STAND_POSTURE.copy()
        # live: a controller that goes quiet mid-swing does not leave the robot on one foot
        self.command_loss = CommandLoss(model.JOINT_NAMES, config.command_loss,
                                        config.physics.control_period)
        self._driver_mode = DriverMode.FOLLOWING
        self._name_index = {name: i for i, name in enumerate(model.JOINT_NAMES)}
        self._count: collections.Counter[str] = collections.Counter()
        self._next_frame_t = 0.0
        self._last_sent = 0.0
        self._fall_reported = False
        self.judge = RunJudge(self.scenario) if config.judge_out else None
        self.state: SensorReading | None = None
        self.worker: RenderWorker | None = None
        self._frame_id = 0
        self._pending: dict[int, tuple[CameraPose, int]] = {}
        self.clock = SectionClock(LOOP_SECTIONS)

    # -- set-up -------------------------------------------------------------------------

    def setup_bus(self) -> None:
        """Spawn the robot, declare publishers and the command subscription."""
        cam = self.config.camera
        self.sim = NaoSim(self.scenario, self.config.physics, gui=self.config.gui)
        self.odometry = LegOdometry.at_start(self.scenario)
        self.camera = XtionCamera(resolution=cam.resolution, seed=cam.seed, noise=cam.noise,
                                  renderer=cam.renderer, threads=cam.render_threads)
        if cam.enabled:
            self.worker = RenderWorker(self.scenario, self.camera)
        b = self.b
        self.state_pub = b.publisher(self.keys.robot_state, RobotState, express=True)
        self.depth_pub = b.publisher(  # shared memory to local subscribers, bytes to remote ones
            self.keys.depth, DepthFrame, express=True,
            shm_bytes=DEPTH_SHM_FRAMES * (2 * self.camera.intrinsics.width
                                          * self.camera.intrinsics.height + 4096))
        b.subscribe(self.keys.joint_command, JointCommand, self._on_command)
        b.subscribe(self.keys.move_box, MoveBox, self._on_move_box)
        self.state = self.sim.read_state()
        self.odometry.update(self.state.q, self.state.imu_quaternion, self.state.foot_force)
        self._publish_state()
        self.pacer.start(time.monotonic())
        self.clock.restart()  # the loop's thread (set-up runs in it too): count from here
        self.state_word = f"running ({self.config.clock})"
        self.log.info("scenario %s, clock %s, camera %s", self.scenario.name, self.config.clock,
                      f"{cam.resolution} at {cam.rate_hz} Hz" if cam.enabled else "off")

    def teardown_bus(self) -> None:
        """Stop the renderer, close the physics client, write the referee's findings."""
        if self.config.clock == "live":
            self.log.info("clock: %s", ", ".join(
                f"{k} {v}" for k, v in self.pacer.counters.report().items()))
        if self.judge is not None:
            self._write_findings(self.config.judge_out)
        if self.worker is not None:
            if self.worker.busy:
                # a frame in flight: take it, so the child is back reading the sentinel
                self.worker.poll(min(0.5, self.stop_time_left()))
            self.worker.close()
        if self.sim is not None:
            self.sim.close()

    def _write_findings(self, path: str) -> None:
        """The referee's findings plus the clock's figures, written atomically."""
        assert self.judge is not None
        findings = self.judge.summary()
        if self.config.clock == "live":
            findings["clock"] = self.pacer.counters.report()
        directory = os.path.dirname(os.path.abspath(path))
        os.makedirs(directory, exist_ok=True)
        tmp = path + ".tmp"
        with open(tmp, "w") as handle:
            json.dump(findings, handle, indent=1)
        os.replace(tmp, path)

    def counters(self) -> dict[str, int]:
        """Heartbeat counters: ticks, commands, frames, skips, drops; live: the clock's."""
        out = super().counters()
        out.update(self._count)
        out["ticks"] = self.tick
        out.update(self.clock.totals_us())
        if self.config.clock == "live":
            c = self.pacer.counters
            out.update({"command_losses": self.command_loss.engagements,
                        "commands_refused_after_loss": self.command_loss.refused})
            out.update({"commands_late": c.late, "periods_missing": c.missing,
                        "overruns": c.overruns,
                        "command_late_max_us": round(1e6 * c.late_max_s),
                        "real_time_factor_permille": round(1e3 * c.real_time_factor)})
        return out

    # -- commands -----------------------------------------------------------------------

    def _on_command(self, _envelope: Envelope, command: JointCommand) -> None:
        with self._command_lock:
            if self.config.clock == "lockstep":
                if len(self._commands) >= MAX_QUEUED_COMMANDS:
                    self._count["commands_dropped"] += 1
                    return
                self._commands.append(command)
            else:
                if self._latest_command is not None:
                    self._count["commands_superseded"] += 1  # two in one period: newest wins
                self._latest_command = command
                self._latest_arrival = time.monotonic()
            self._command_lock.notify()

    def _on_move_box(self, _envelope: Envelope, message: MoveBox) -> None:
        """A box to move (taken on by the main loop at its next period)."""
        self._box_orders.append(BoxMoveOrder(patch=message.patch, x=message.x, y=message.y,
                                             yaw=message.yaw, speed_mps=message.speed_mps))

    def _move_boxes(self) -> None:
        """Start the moves ordered or due, slide the boxes one period, tell the world."""
        assert self.sim is not None
        while self._box_orders:
            order = self._box_orders.popleft()
            try:
                self.scene.order(order)
            except InputError as exc:
                self._count["move_box_refused"] += 1
                self.log.warning("MoveBox refused: %s", exc)
                continue
            self._count["move_box"] += 1
            self.log.info("box %d moves to (%.2f, %.2f) at %.2f m/s (MoveBox)", order.patch,
                          order.x, order.y, order.speed_mps)
        if self._scripts:
            torso = self.sim.ground_truth().torso.position  # the world reacts to the robot
            for script in list(self._scripts):
                if script.due(self.sim.t, (float(torso[0]), float(torso[1])),
                              self.scene.poses[script.order.patch]):
                    self._scripts.remove(script)
                    self.scene.order(script.order)
                    self._count["move_box"] += 1
                    self.log.info("box %d moves to (%.2f, %.2f) at t = %.2f s (script %s)",
                                  script.order.patch, script.order.x, script.order.y,
                                  self.sim.t, script.text)
        if not self.scene.moving:
            return
        changed = self.scene.step(self.config.physics.control_period)
        if not changed:
            return
        terrain = self.scene.scenario()
        for index in changed:
            pose = self.scene.poses[index]
            self.sim.place_box(index, pose.x, pose.y, pose.yaw, terrain)
        if self.judge is not None:
            self.judge.scenario = terrain

    def _moved_boxes(self) -> tuple[tuple[int, float, float, float], ...]:
        """(index, x, y, yaw) of every box that has left its place (for the renderer)."""
        return tuple((i, self.scene.poses[i].x, self.scene.poses[i].y, self.scene.poses[i].yaw)
                     for i in sorted(self.scene.moved))

    def _apply(self, command: JointCommand) -> None:
        self._count["commands"] += 1
        self._targets = self._merged(command)

    def _merged(self, command: JointCommand) -> np.ndarray:
        """The targets once ``command`` is applied (the joints it names; unknown ones counted)."""
        targets = self._targets.copy()
        for name, value in zip(command.joint_names, command.positions, strict=True):
            index = self._name_index.get(name)
            if index is None:
                self._count["unknown_joints"] += 1
                if self._count["unknown_joints"] == 1:
                    self.log.warning("JointCommand names an unknown joint %r (ignored)", name)
                continue
            if math.isfinite(float(value)):
                targets[index] = float(value)
        # one motor drives both HipYawPitch joints: the left one's value wins
        for slave, (master, _, _) in model.MIMIC_JOINTS.items():
            targets[self._name_index[slave]] = targets[self._name_index[master]]
        return targets

    def _follow_live(self, command: JointCommand | None) -> None:
        """Live: apply the period's command, unless the driver has taken over (command loss)."""
        assert self.state is not None
        followed = False
        if command is not None:
            self._count["commands"] += 1
            targets = self._merged(command)
            followed = self.command_loss.accept(targets, self.state_q())
            if followed:
                self._targets = targets
            elif self.command_loss.refused == 1 or self.command_loss.refused % 100 == 0:
                self.log.warning("JointCommand refused after a command loss (%d so far): its "
                                 "targets do not start from where the robot stands",
                                 self.command_loss.refused)
        if not followed:
            self._targets = self.command_loss.targets(self._targets, self.state.foot_force)
        mode = self.command_loss.mode
        if mode != self._driver_mode:
            self._driver_mode = mode
            if mode == DriverMode.FOLLOWING:
                self.state_word = f"running ({self.config.clock})"
                self.log.info("a controller starts from the held posture: following its "
                              "commands again")
            else:
                # (a heartbeat's state word holds 64 code points)
                self.state_word = (f"safe posture ({mode}): no command for "
                                   f"{self.config.command_loss.timeout_s:.2f} s")
                self.log.warning("no JointCommand for %.2f s: %s", self.config.command_loss
                                 .timeout_s, "lowering the lifted foot" if mode ==
                                 DriverMode.LOWERING else "holding (double support)")

    # -- main loop ----------------------------------------------------------------------

    def step(self) -> None:
        """One iteration: a control period (or a wait for a command in lockstep)."""
        assert self.sim is not None
        if self.sim.fall is not None:
            self._report_fall()
            self.stop_event.wait(self.config.lockstep_resend_s)
            self._publish_state()
            return
        if self.config.clock == "lockstep":
            self._step_lockstep()
        else:
            self._step_live()

    def _step_lockstep(self) -> None:
        rendering = self.worker is not None and self.worker.busy
        with self._command_lock:
            if not self._commands:
                # a frame in the renderer: wake up soon to publish it
                self._command_lock.wait(0.005 if rendering else self.config.lockstep_resend_s)
            command = self._commands.popleft() if self._commands else None
        self.clock.lap("wait")
        if rendering:
            self._collect_frame(0.0)
            self.clock.lap("camera")
        if command is None:
            idle = time.monotonic() - self._last_sent
            wait = (self.config.lockstep_resend_s if self._count["commands"] == 0
                    else self.config.lockstep_idle_resend_s)
            if idle >= wait - 1e-3:
                self._publish_state()  # nobody drives the clock: repeat the present
            return
        self._apply(command)
        self.clock.lap("apply")
        self._advance()

    def _step_live(self) -> None:
        """One paced-lockstep period: wait for its command (or its deadline), then step."""
        with self._command_lock:
            while not self.stop_event.is_set():
                now = time.monotonic()
                deadline = self.pacer.deadline(self._latest_command is not None)
                if now >= deadline:
                    break
                # woken early by a command: the deadline moves to the due time
                self._command_lock.wait(deadline - now)
            if self.stop_event.is_set():
                return
            command, self._latest_command = self._latest_command, None
            arrival, self._latest_arrival = self._latest_arrival, None
            start = self.pacer.begin(time.monotonic(), arrival)
        self.clock.lap("wait")
        self._follow_live(command)
        self.clock.lap("apply")
        if start.kind == PeriodKind.MISSING and self.pacer.counters.missing == 1:
            self.log.warning("no JointCommand within %.0f ms of a period's due time: "
                             "holding the last targets (counted: periods_missing)",
                             1e3 * self.config.live_command_wait_s)
        self._advance()

    def _advance(self) -> None:
        assert self.sim is not None
        clock = self.clock
        self._move_boxes()
        self.state = self.sim.step_control(self._targets)
        self.tick += 1
        clock.lap("physics")
        self.odometry.update(self.state.q, self.state.imu_quaternion, self.state.foot_force)
        clock.lap("estimate")
        # the state first: the controller computes the next command while the referee
        # and the camera below take their turn
        self._publish_state()
        clock.lap("publish_state")
        if self.judge is not None:
            self.judge.update(self.sim.ground_truth())
            for index in self.scene.moved:
                links = self.sim.box_contacts(index)
                if links:
                    self.judge.box_touched(index, links)
            clock.lap("judge")
        if self.sim.fall is not None:
            self._report_fall()
            return
        self._maybe_capture()
        clock.lap("camera")

    def _report_fall(self) -> None:
        assert self.sim is not None and self.sim.fall is not None
        if not self._fall_reported:
            self._fall_reported = True
            if self.judge is not None:
                self.judge.fall(self.sim.fall.reason)
            self.state_word = "fallen"
            self.log.warning("NAO fell at t = %.2f s: %s; stepping stopped", self.sim.fall.t,
                             self.sim.fall.reason)

    def _maybe_capture(self) -> None:
        assert self.sim is not None
        cam = self.config.camera
        if self.worker is None:
            return
        self._collect_frame(0.0)
        if self.sim.t + 1e-9 < self._next_frame_t:
            return
        interval = 1.0 / cam.rate_hz
        self._next_frame_t += interval
        if self._next_frame_t <= self.sim.t:  # fell behind: skip the missed frames
            missed = math.floor((self.sim.t - self._next_frame_t) / interval) + 1
            self._count["camera_skipped"] += missed
            self._next_frame_t += missed * interval
        if cam.only_when_subscribed and not self._depth_wanted():
            self._count["camera_unwatched"] += 1
            return
        if self.worker.busy:  # the renderer is still on the previous frame
            if self.config.clock == "live":
                self._count["camera_skipped"] += 1
                return
            self._collect_frame(RENDER_TIMEOUT_S)  # lockstep: every due frame is rendered
        truth = self.sim.ground_truth()  # where the robot really is: what the lens sees
        self._frame_id += 1
        # the capture stamp is on the robot's clock (RobotState.tick x control period), in
        # lockstep and live alike: the mapping looks the robot's pose up at it, as tf2 does
        stamp_ns = round(self.tick * self.config.physics.control_period * 1e9)
        self._pending[self._frame_id] = (self.odometry.camera, stamp_ns)
        self.worker.request(RenderRequest(
            frame_id=self._frame_id, base_position=truth.torso.position,
            base_quaternion=matrix_quaternion(truth.torso.rotation), q=self.state_q(),
            camera_position=truth.camera.position, camera_rotation=truth.camera.rotation,
            boxes=self._moved_boxes()))

    def state_q(self) -> np.ndarray:
        """Joint angles of the present state."""
        assert self.state is not None
        return np.asarray(self.state.q, dtype=np.float64)

    def _collect_frame(self, timeout: float) -> None:
        assert self.worker is not None
        result = self.worker.poll(timeout)
        if result is None:
            return
        frame_id, depth = result  # in the worker's shared memory: encoded (copied) below
        estimate, stamp = self._pending.pop(frame_id)
        k = self.camera.intrinsics
        # the pose published is what the robot believes (kinematics + IMU + leg odometry)
        self.depth_pub.put(DepthFrame(
            width=k.width, height=k.height, fx=k.fx, fy=k.fy, cx=k.cx, cy=k.cy,
            depth=depth, camera_position=estimate.position.copy(),
            camera_orientation=matrix_quaternion(estimate.rotation), capture_stamp_ns=stamp))
        self._count["camera_frames"] += 1

    def _depth_wanted(self) -> bool:
        return self.depth_pub.has_subscribers()

    def _publish_state(self) -> None:
        state = self.state
        if state is None:
            return
        torso = self.odometry.torso
        left, right = state.foot_force["left"], state.foot_force["right"]
        self.state_pub.put(RobotState(
            tick=self.tick, joint_names=list(model.JOINT_NAMES),
            joint_positions=state.q, joint_velocities=state.dq,
            base_position=torso.position.copy(),
            base_orientation=matrix_quaternion(torso.rotation),
            imu_orientation=_unit(state.imu_quaternion),
            imu_angular_velocity=state.gyro, imu_linear_acceleration=state.accelerometer,
            left_fsr=state.fsr_left, right_fsr=state.fsr_right,
            left_contact=bool(left > CONTACT_FORCE), right_contact=bool(right > CONTACT_FORCE),
            fallen=state.fallen))
        self._last_sent = time.monotonic()
