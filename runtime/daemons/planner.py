"""The off-board planning daemon: depth -> elevation map, goal -> RRT footstep plan.

Three threads, so that mapping never blocks planning and neither stalls the bus:

- mapping: fuses the newest DepthFrame (older queued frames are skipped and
  counted: the map wants the freshest view, not a backlog) and publishes the
  fused map at ``mapping.fused_map_rate``;
- visibility clean-up: at ``mapping.visibility_cleanup_rate`` it ray-traces
  a snapshot of the map and clears the cells seen through, off the mapping
  thread;
- planning: answers each Goal query: it takes the current map (or the
  configured map file), fills the safe zone under the robot's feet (from the
  gait daemon's GaitState), plans, publishes the FootstepPlan and the tree,
  waits for the robot's PlanAck and replies with a GoalReply. It then follows
  the walk (``[replan]``): at each landing it replans from the stance a few
  steps ahead when the remaining steps break R1-R3 on the map as it is now, or when the
  plan is a stage towards a goal not yet on the known map
  (:mod:`runtime.planning.exploration`), or (``replan.on_landing``) when the
  landed foot is off its plan by the robot's estimate; the gait joins the new
  plan at a step boundary.

Depth frames are placed by the robot's own estimate: the gait's BasePose and
the head joints of the RobotState at the frame's capture stamp (robot clock),
from a short history (:mod:`runtime.estimation.pose_buffer`); the map's
horizontal variances grow with the pose covariance, and the robot's own feet
and legs are left out (:mod:`runtime.mapping.self_filter`).

The watchdog is fed only while all three threads and the main loop make
progress: each reports every iteration (at most 0.1 s apart while idle) and a
plan runs within its declared budget (``plan_stall_s``); a hung thread stops
the pings and systemd restarts the daemon. SIGTERM stops the daemon within
2 s, a plan in progress included (it is abandoned, its goal answered). Goals
wait in a bounded queue that drops the oldest (answered "superseded",
counted); every refused message is counted in ``rejected_messages``.
"""

from __future__ import annotations

import copy
import dataclasses
import threading
import time
import uuid
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from protocol import (
    DepthFrame,
    ElevationMap,
    Envelope,
    ExecutionStatus,
    FootstepPlan,
    GaitState,
    Goal,
    GoalReply,
    InputError,
    PlanAck,
    PlannerTree,
    ProtocolError,
    RobotState,
    decode,
    encode,
)
from protocol.mapfile import GridMap, load_map
from protocol.messages import MAX_TREE_VERTICES, BasePose
from runtime.capability import Capability, load_capability, resolve
from runtime.config import param
from runtime.daemons.base import BusDaemon
from runtime.daemons.counters import SharedCounters
from runtime.daemons.queues import DropOldestQueue
from runtime.estimation.body_frames import BodyFrames, Placement, in_world, quaternion_matrix
from runtime.estimation.pose_buffer import ExtrapolationError, PoseBuffer, StampedPose
from runtime.mapping.config import MappingConfig
from runtime.mapping.mapper import ElevationMapper, grid_map_of
from runtime.mapping.motion import MotionUncertainty
from runtime.mapping.projection import CameraIntrinsics, CameraPose
from runtime.mapping.safe_zone import apply_safe_zone
from runtime.mapping.self_filter import FootBox
from runtime.mapping.shadows import fill_shadows
from runtime.mapping.visibility import visibility_cleanup
from runtime.planning.config import PlannerConfig
from runtime.planning.exploration import DistanceField, distance_to_goal, staging_point
from runtime.planning.model import FootPose, PlanResult, Stance
from runtime.planning.model import Goal as PlanGoal
from runtime.planning.plan_message import plan_message
from runtime.planning.planner import Planner
from runtime.planning.warmup import JitWatch, compiled_signatures, warm_up_planner
from runtime.service import BusConfig

IDLE_BEAT_S = 0.1  # [s] longest a waiting worker goes without reporting progress
STATUS_MAX_AGE_S = 1.0  # [s] an ExecutionStatus older than this is not the robot's present
WALK_LOST_S = 10.0  # [s] no ExecutionStatus this long (the gait sends >= 5 Hz): walk lost
CLEANUP_STALL_S = 5.0  # [s] one visibility clean-up (tens of ms on a 4 m map) past this: hung


@dataclass
class ReplanConfig:
    """Mapping and replanning while the robot walks (``[replan]``)."""

    enabled: bool = param(True, doc="follow each walk: replan from a stance ahead when the "
                                    "map, the landings or the staging call for it")
    lead_steps: int = param(3, ge=1, le=10,
                            doc="a new plan starts this many steps after the one under way "
                                "(the robot walks on while it is planned and checked)")
    on_landing: bool = param(
        False, doc="replan when a foot lands off its plan by the robot's estimate. Off: the "
                   "gait places each step relative to where it believes its feet are (the "
                   "plan), not where the estimate puts them, so a plan moved to the estimate "
                   "lands as far off the plan as before (seeds 1016 and 1019 of "
                   "bench/robustness: 12.7 and 13.9 mm with it); it needs the gait to take "
                   "the estimate as its frame")
    landing_tolerance: float = param(0.01, unit="m", gt=0.0,
                                     doc="a foot landed this far from its planned pose "
                                         "(estimated: BasePose and the leg's kinematics): "
                                         "replan from where the feet are")
    explore: bool = param(True, doc="a goal not on the known map is walked to in stages: "
                                    "each plans to the known place nearest to it "
                                    "(runtime.planning.exploration) and is replanned as "
                                    "cells come in")
    staging_reach: float = param(1.5, unit="m", gt=0.0,
                                 doc="a staging point lies at most this far from the robot")
    staging_progress: float = param(0.05, unit="m", ge=0.0,
                                    doc="a new staging plan replaces the one walked only "
                                        "when its end is this much nearer to the goal")
    max_replans: int = param(200, ge=0, doc="replans per goal at most")
    staging_budget: int = param(4000, ge=100,
                                doc="rrt.i_max and anytime.expansions of a plan to a staging "
                                    "point (a stage is short; a failed one must fail fast: "
                                    "the robot walks on meanwhile)")
    staging_candidates: int = param(3, ge=1, le=10,
                                    doc="staging points tried, nearest to the goal first")


@dataclass
class PlannerDaemonConfig:
    """Configuration of the planning daemon (``config/planner.toml``)."""

    bus: BusConfig = param(default_factory=BusConfig)
    log_level: str = param("INFO", choices=("DEBUG", "INFO", "WARNING", "ERROR"))
    map_source: str = param("depth", choices=("depth", "file"),
                            doc="depth: build the map from the camera; file: use map_file")
    map_file: str = param("", doc="DESIGN 4.1 .npz used when map_source = 'file'")
    mapping: MappingConfig = param(default_factory=MappingConfig)
    planner: PlannerConfig = param(default_factory=PlannerConfig)
    replan: ReplanConfig = param(default_factory=ReplanConfig)
    min_frames: int = param(10, ge=0, doc="depth frames fused before a goal is planned")
    frames_timeout_s: float = param(20.0, unit="s", gt=0.0,
                                    doc="give up waiting for min_frames after this long")
    seed: int = param(0, ge=0, doc="planner seed (deterministic plans per goal)")
    ack_timeout_s: float = param(5.0, unit="s", gt=0.0, doc="wait for the robot's PlanAck")
    gait_state_wait_s: float = param(3.0, unit="s", ge=0.0,
                                     doc="a goal without a recent GaitState (a planner just "
                                         "started, a link just restored) waits this long "
                                         "for one")
    gait_state_max_age_s: float = param(
        0.5, unit="s", gt=0.0, doc="a GaitState older than this is stale: the robot may have "
                                   "moved since (the gait daemon sends them at 50 Hz)")
    plan_stall_s: float = param(15.0, unit="s", gt=0.0,
                                doc="a plan running longer than this counts as hung: the "
                                    "watchdog is no longer fed (anytime plans stop at "
                                    "planner.anytime.time_cap)")
    goal_queue: int = param(8, ge=1, le=1024, doc="goals waiting to be planned; a newer one "
                                                  "pushes the oldest out (refused, counted)")
    fill_shadows: int = param(
        3, ge=0, le=20, doc="[cells] unknown runs this short between known cells take the "
                            "lower height before planning (the strip a step down hides "
                            "below its edge; runtime.mapping.shadows); 0 = off")
    camera_pose: str = param(
        "base_pose", choices=("base_pose", "frame"),
        doc="where a depth frame was seen from: base_pose: the robot's estimate (the gait's "
            "BasePose) at the frame's capture stamp, through the head joints of the "
            "RobotState of that tick; frame: the pose the frame carries (synthetic frames)")
    pose_history_s: float = param(2.0, unit="s", gt=0.0, doc="base poses kept for look-up")
    pose_wait_s: float = param(0.2, unit="s", ge=0.0,
                               doc="a frame newer than the newest pose waits this long for it "
                                   "(then dropped, counted: frames_unposed)")

    def validate(self) -> None:
        """A file map needs a file."""
        from protocol.errors import ConfigError

        if self.map_source == "file" and not self.map_file:
            raise ConfigError("map_source = 'file' needs map_file", field="map_file")


@dataclass
class Walk:
    """A goal being walked: the plan the robot executes now and whether it is a stage.

    Attributes:
        goal_id: The goal's id (every plan of the walk carries it).
        goal: The goal region.
        result: The plan executed now (its steps and tree, for replanning).
        plan_id: That plan's id.
        staged: The plan ends at a staging point, not in the goal region.
    """

    goal_id: str
    goal: PlanGoal
    result: PlanResult
    plan_id: str
    staged: bool


class PlannerDaemon(BusDaemon):
    """Depth frames and goals in; maps, plans and trees out."""

    def __init__(self, config: PlannerDaemonConfig, *, base_dir: str = "", **kwargs: Any) -> None:
        super().__init__("planner", config.bus, base_dir=base_dir, **kwargs)
        self.config = config
        self.mapper = ElevationMapper(config.mapping)
        self.map_lock = threading.Lock()
        self.file_map: GridMap | None = None
        # what the gait can walk: every plan satisfies it (the gait daemon checks it too)
        self.capability = (load_capability(resolve(config.planner.capability, base_dir))
                           if config.planner.capability else None)
        # the step timing the gait runs and the robot's control tick: plans carry it
        self.timing = (self.capability or Capability()).timing
        if config.map_source == "file":
            import os

            path = config.map_file
            if base_dir and not os.path.isabs(path):
                path = os.path.join(base_dir, path)
            self.file_map = load_map(path)
        self.goals: DropOldestQueue[tuple[Any, Goal]] = DropOldestQueue(config.goal_queue)
        self._awaited_plan = ""  # the plan whose PlanAck the planning thread waits for
        self._ack: PlanAck | None = None
        self.ack_event = threading.Condition()
        # updated from the mapping, clean-up and planning threads and the Zenoh callbacks
        self.stats = SharedCounters(("frames_fused", "frames_dropped", "frames_skipped",
                                     "cells_cleared", "plans", "plans_failed", "goals_refused",
                                     "goals_superseded", "plans_capped", "jit_after_ready",
                                     "acks_unexpected", "frames_unposed", "poses_refused",
                                     "replans", "replans_failed", "replans_refused",
                                     "replan_latency_ms_max", "stages"))
        self._threads: list[threading.Thread] = []
        self._frames_seen = 0
        self.jit_watch: JitWatch | None = None  # set by warm_up
        # the robot's recent poses and joint angles on its clock (tf2's buffer)
        self.poses = PoseBuffer(config.pose_history_s)
        self.pose_lock = threading.Condition()
        self.body = BodyFrames()
        self.motion = MotionUncertainty()
        self._walk: Walk | None = None  # the walk the planning thread follows after a goal
        self._field: DistanceField | None = None  # the last staging decision's way to the goal
        # plans to staging points: short, with a small budget (they must fail fast)
        self._staging_config = copy.deepcopy(config.planner)
        self._staging_config.rrt.i_max = config.replan.staging_budget
        self._staging_config.anytime.expansions = config.replan.staging_budget

    # --- bus -------------------------------------------------------------
    def warm_up(self) -> None:
        """Compile every kernel the daemon uses (mapping and planning) before READY.

        The mapping path runs on a synthetic depth frame that went through the
        wire codec (decoded arrays are read-only: another numba signature than
        a fresh array), including the visibility clean-up and the safe zone;
        the planning path runs every algorithm, replanning and plan checks on
        maps from a file and from that depth frame (``warm_up_planner``). A fresh
        install compiles here (numba caches the machine code on disk, so later
        starts load it); after this, :attr:`jit_watch` reports anything that
        still specialises, which would cost its compile time inside a plan.
        """
        started = time.monotonic()
        depth_grid = self._warm_up_mapping()
        plans = warm_up_planner(self.config.planner, [depth_grid], self.capability)
        self.jit_watch = JitWatch()
        self.log.info("kernels ready in %.1f s (%d warm-up plans, %d kernel signatures)",
                      time.monotonic() - started, plans, len(compiled_signatures()))

    def _warm_up_mapping(self) -> GridMap:
        """Fuse a decoded synthetic depth frame of a floor as live frames are; the map."""
        config = self.config.mapping
        mapper = ElevationMapper(config)
        intrinsics = CameraIntrinsics.xtion_vga().scaled(80, 60)
        pose = CameraPose.looking_at([0.0, 0.0, 0.5], [0.8, 0.0, 0.0])
        v, u = np.mgrid[0:intrinsics.height, 0:intrinsics.width]
        rays = np.stack([(u - intrinsics.cx) / intrinsics.fx, (v - intrinsics.cy) / intrinsics.fy,
                         np.ones(u.shape)], axis=-1)  # optical frame, z = 1
        down = -(rays @ pose.rotation.T)[..., 2]  # world z drop per unit of depth
        depth_m = np.where(down > 1e-3, pose.translation[2] / np.maximum(down, 1e-3), 0.0)
        depth_mm = np.where(depth_m < 4.0, np.round(1e3 * depth_m), 0).astype(np.uint16)
        frame = DepthFrame(width=intrinsics.width, height=intrinsics.height,
                           fx=intrinsics.fx, fy=intrinsics.fy, cx=intrinsics.cx,
                           cy=intrinsics.cy, depth=depth_mm,
                           camera_position=pose.translation.copy(),
                           camera_orientation=Rotation.from_matrix(pose.rotation).as_quat(),
                           capture_stamp_ns=1_000_000_000)
        wire_frame = decode(encode(frame, sender=self.name))
        assert isinstance(wire_frame, DepthFrame)
        if config.motion == "robot-centric":
            mapper.follow(0.0, 0.0)
        # the live path: the pose looked up from the robot's estimate, with its rotation
        # covariance (other array flags than the decoded frame's own pose)
        estimated = CameraPose(pose.rotation.copy(), pose.translation.copy())
        rotation_cov = np.eye(6)[3:, 3:] * 1e-6
        for k in range(2):
            mapper.add_depth_message(wire_frame)
            mapper.add_motion_uncertainty(1e-9, 1e-9, 1e-9, 0.0)
            mapper.add_depth_message(wire_frame, estimated, rotation_cov,
                                     [FootBox(0.3, 0.05, 0.0, 0.0), FootBox(0.3, -0.05, 0.0, 0.0)])
            if config.enable_visibility_cleanup:
                snapshot = mapper.visibility_snapshot(1.0 + 0.1 * k)
                mapper.apply_visibility_cleanup(visibility_cleanup(snapshot))
        grid = grid_map_of(mapper.snapshot())
        ElevationMap.from_grid(grid)
        feet = ([0.0, 0.055, 0.0, 0.0], [0.0, -0.055, 0.0, 0.0])
        return apply_safe_zone(grid, feet[0], feet[1], config.safe_zone)

    def setup_bus(self) -> None:
        """Warm up, then declare publishers, the goal queryable and the subscriptions."""
        self.warm_up()
        b = self.b
        self.map_pub = b.publisher(self.keys.map, ElevationMap)
        self.plan_pub = b.publisher(self.keys.plan, FootstepPlan)
        self.tree_pub = b.publisher(self.keys.planner_tree, PlannerTree)
        self.depth = b.latest(self.keys.depth, DepthFrame)
        self.gait_state = b.latest(self.keys.gait_state, GaitState)
        self.status = b.latest(self.keys.execution_status, ExecutionStatus)
        if self.config.camera_pose == "base_pose":
            b.subscribe(self.keys.base_pose, BasePose, self._on_base_pose)
            b.subscribe(self.keys.robot_state, RobotState, self._on_robot_state)
        b.subscribe(self.keys.plan_ack, PlanAck, self._on_ack)
        self.queryable = self.session.declare_queryable(self.keys.goal, self._on_goal_query)
        for name, target in (("mapping", self._mapping_loop), ("cleanup", self._cleanup_loop),
                             ("planning", self._planning_loop)):
            self.watch(name)  # the watchdog is fed only while this thread makes progress
            thread = threading.Thread(target=self._guard(name, target), name=name, daemon=True)
            thread.start()
            self._threads.append(thread)

    def teardown_bus(self) -> None:
        """Stop taking goals, answer the queued ones, join the workers within the stop budget.

        A plan still running when the budget is spent is abandoned (the threads are
        daemon threads: the process exits without them).
        """
        try:
            self.queryable.undeclare()
        except Exception:
            self.log.debug("goal queryable already gone")
        for query, goal in self.goals.drain():
            self._reply(query, GoalReply(goal_id=goal.goal_id, accepted=False,
                                         reason="the planner is stopping"))
        with self.ack_event:
            self.ack_event.notify_all()  # an ack wait ends at once
        for thread in self._threads:
            thread.join(self.stop_time_left())
            if thread.is_alive():
                self.log.warning("%s thread still busy at shutdown: abandoned", thread.name)
                self.abandon(f"the {thread.name} thread")

    def check_jit(self, where: str) -> None:
        """Count and log kernel specialisations that appeared since the last check.

        Nothing should specialise after READY (the warm-up covers every path):
        one that does cost its compile or cache-load time inside ``where``.
        """
        if self.jit_watch is None:
            return
        new = self.jit_watch.new()
        if new:
            self.jit_watch.mark()
            self.stats.add("jit_after_ready", len(new))
            self.log.warning("%s: %d kernel specialisations after READY (the warm-up missed "
                             "them): %s", where, len(new), "; ".join(new)[:500])

    def _guard(self, name: str, loop: Any) -> Any:
        def run() -> None:
            try:
                loop()
                self.unwatch(name)  # ended on purpose (stop, or nothing to do)
            except Exception:
                self.log.exception("%s thread failed: stopping the daemon", name)
                self.request_stop("worker thread failed")
        return run

    def counters(self) -> dict[str, int]:
        """Bus counters plus mapping and planning figures."""
        out = super().counters()
        out.update(self.stats.snapshot())
        return out

    def _on_ack(self, _envelope: Envelope, ack: PlanAck) -> None:
        with self.ack_event:
            if not self._awaited_plan or ack.plan_id != self._awaited_plan:
                # an ack for no plan of ours (or one given up on): kept, it would pile up
                self.stats.add("acks_unexpected")
                self.reject("unexpected_ack")
                return
            self._ack = ack
            self.ack_event.notify_all()

    def _on_base_pose(self, _envelope: Envelope, pose: BasePose) -> None:
        with self.pose_lock:
            kept = self.poses.add_pose(pose.tick * self.timing.control_period, pose.position,
                                       pose.orientation, pose.covariance)
            self.pose_lock.notify_all()
        if not kept:
            self.stats.add("poses_refused")

    def _on_robot_state(self, _envelope: Envelope, state: RobotState) -> None:
        if len(state.joint_names) != len(self.body.joint_names):
            self.stats.add("poses_refused")
            return
        with self.pose_lock:
            self.poses.add_joints(state.tick * self.timing.control_period, state.joint_positions)
            self.pose_lock.notify_all()

    def pose_at(self, stamp_s: float, wait_s: float = 0.0) -> StampedPose:
        """The robot's estimated pose and joints at ``stamp_s``, waiting up to ``wait_s`` for it.

        Raises:
            ExtrapolationError: No pose (or no joint angles) around ``stamp_s``.
        """
        deadline = time.monotonic() + wait_s
        with self.pose_lock:
            while True:
                try:
                    return self.poses.lookup(stamp_s)
                except ExtrapolationError as exc:
                    remaining = deadline - time.monotonic()
                    if not exc.too_new or remaining <= 0.0 or self.stop_event.is_set():
                        raise
                    self.pose_lock.wait(min(remaining, 0.02))

    def camera_pose_of(self, pose: StampedPose) -> tuple[CameraPose, list[FootBox]]:
        """The camera's pose in the world at ``pose``, and where the feet were then.

        The camera: world -> torso -> head -> optical frame; the feet: the
        self-filter's boxes (the robot's own legs are not terrain).
        """
        torso = Placement(pose.position, quaternion_matrix(pose.quaternion))
        frames = self.body.torso_frames(pose.joints)
        camera = in_world(torso, frames["camera"])
        feet = []
        for side in ("left", "right"):
            x, y, z, yaw = in_world(torso, frames[side]).xyz_yaw()
            feet.append(FootBox(float(x), float(y), float(z), float(yaw)))
        return CameraPose(camera.rotation, camera.position), feet

    def _on_goal_query(self, query: Any) -> None:
        try:
            payload = query.payload.to_bytes() if query.payload is not None else b""
            goal = decode(payload)
            if not isinstance(goal, Goal):
                raise ProtocolError(f"expected a Goal, got {type(goal).__name__}", field="type")
        except ProtocolError as exc:
            self.stats.add("goals_refused")
            self.reject("bad_goal")
            self._reply(query, GoalReply(accepted=False, reason=f"bad goal: {exc}"))
            return
        except Exception as exc:  # a query without a usable payload: answered, never raised
            self.stats.add("goals_refused")
            self.reject("bad_goal")
            self._reply(query, GoalReply(accepted=False, reason=f"bad goal query: {exc}"[:300]))
            return
        if self.stop_event.is_set():
            self._reply(query, GoalReply(goal_id=goal.goal_id, accepted=False,
                                         reason="the planner is stopping"))
            return
        evicted = self.goals.put((query, goal))
        if evicted is not None:  # the newest goal is what the user wants now
            self.stats.add("goals_superseded")
            old_query, old_goal = evicted
            self._reply(old_query, GoalReply(goal_id=old_goal.goal_id, accepted=False,
                                             reason="superseded: newer goals queued"))

    def _reply(self, query: Any, reply: GoalReply) -> None:
        try:
            query.reply(query.key_expr, encode(reply, sender=self.name))
        except Exception:
            self.log.exception("could not reply to a goal query")
        finally:
            query.drop()

    # --- mapping ---------------------------------------------------------
    def _mapping_loop(self) -> None:
        next_publish = 0.0
        period = 1.0 / self.config.mapping.fused_map_rate
        while not self.stop_event.is_set():
            self.alive("mapping")
            if self.config.map_source == "depth" and self.depth.wait(0.1):
                received = self.depth.received
                frame = self.depth.take()
                self.stats.add("frames_skipped", max(0, received - self._frames_seen - 1))
                self._frames_seen = received
                if frame is not None:
                    self._fuse(frame)
            elif self.config.map_source == "file":
                self.stop_event.wait(0.1)
            now = time.monotonic()
            if now >= next_publish:
                next_publish = now + period
                grid = self.current_map()
                if grid is not None:
                    self.map_pub.put(ElevationMap.from_grid(grid))
                self.check_jit("mapping")

    def _fuse(self, frame: DepthFrame) -> None:
        camera: CameraPose | None = None
        rotation_cov = None
        estimate: StampedPose | None = None
        feet: list[FootBox] | None = None
        if self.config.camera_pose == "base_pose":
            stamp_s = int(frame.capture_stamp_ns) * 1e-9
            try:
                estimate = self.pose_at(stamp_s, self.config.pose_wait_s)
                camera, feet = self.camera_pose_of(estimate)
            except (ExtrapolationError, InputError) as exc:
                count = self.stats.add("frames_unposed")
                if count == 1 or count % 100 == 0:
                    self.log.warning("depth frame dropped (%d so far): %s", count, exc)
                return
            rotation_cov = estimate.covariance[3:, 3:]
        gait = self.gait_state.get()
        with self.map_lock:
            if self.config.mapping.motion == "robot-centric":
                if estimate is not None:
                    self.mapper.follow(float(estimate.position[0]), float(estimate.position[1]))
                elif gait is not None:
                    mid = 0.5 * (gait.left_foot[:2] + gait.right_foot[:2])
                    self.mapper.follow(float(mid[0]), float(mid[1]))
            try:
                if estimate is not None:
                    # the cells seen before drift away from the robot by as much as its pose
                    # became less certain since the last frame (elevation_mapping)
                    grown = self.motion.increment(estimate.covariance)
                    if not grown.is_zero:
                        self.mapper.add_motion_uncertainty(
                            grown.height, grown.horizontal_x, grown.horizontal_y,
                            grown.horizontal_xy)
                report = self.mapper.add_depth_message(frame, camera, rotation_cov, feet)
            except InputError as exc:
                self.stats.add("frames_dropped")
                self.reject("depth_frame")
                self.log.warning("depth frame dropped: %s", exc)
                return
        if report.accepted:
            self.stats.add("frames_fused")
        else:
            self.stats.add("frames_dropped")
            self.reject("depth_frame")
            self.log.warning("depth frame dropped: %s", report.reason)

    def _cleanup_loop(self) -> None:
        config = self.config.mapping
        if not config.enable_visibility_cleanup or self.config.map_source != "depth":
            return
        period = 1.0 / config.visibility_cleanup_rate
        due = time.monotonic() + period
        while not self.stop_event.wait(min(IDLE_BEAT_S, max(0.0, due - time.monotonic()))):
            self.alive("cleanup")
            if time.monotonic() < due:
                continue
            due += period
            frame_stamp = self._newest_stamp()
            if frame_stamp is None:
                continue
            with self.busy("cleanup", CLEANUP_STALL_S):
                with self.map_lock:
                    snapshot = self.mapper.visibility_snapshot(frame_stamp)
                result = visibility_cleanup(snapshot)  # the long part, without the lock
                with self.map_lock:
                    self.stats.add("cells_cleared", self.mapper.apply_visibility_cleanup(result))

    def _newest_stamp(self) -> float | None:
        frame = self.depth.get()
        if frame is None or self.stats["frames_fused"] == 0:
            return None
        return int(frame.capture_stamp_ns) * 1e-9

    def current_map(self) -> GridMap | None:
        """The map planning would use now (before the safe zone)."""
        if self.file_map is not None:
            return self.file_map
        if self.stats["frames_fused"] == 0:
            return None
        with self.map_lock:
            raw = self.mapper.snapshot()  # a copy; fusing it (up to 0.1 s) must not block frames
        return grid_map_of(raw)

    def planning_map(self) -> GridMap | None:
        """The map plans are made on: the current map, its short step-down shadows filled."""
        grid = self.current_map()
        if grid is None or self.file_map is not None or self.config.fill_shadows == 0:
            return grid
        return fill_shadows(grid, self.config.fill_shadows)

    # --- planning --------------------------------------------------------
    def _planning_loop(self) -> None:
        while not self.stop_event.is_set():
            self.alive("planning")
            item = self.goals.get(timeout=IDLE_BEAT_S)
            if item is None:
                continue
            query, goal = item
            self._walk = None
            try:
                reply = self.handle_goal(goal)
            except Exception as exc:
                self.log.exception("planning failed")
                reply = GoalReply(goal_id=goal.goal_id, accepted=False,
                                  reason=f"planner error: {exc}")
            self._reply(query, reply)
            walk, self._walk = self._walk, None
            if reply.accepted and walk is not None and self.config.replan.enabled:
                try:
                    self.follow(walk)
                except Exception:
                    self.log.exception("goal %s: following the walk failed", walk.goal_id)

    def _wait_for_gait_state(self) -> GaitState | None:
        """The robot's GaitState if one is recent, waiting ``gait_state_wait_s`` for it.

        A state from before a cut link or a restart says where the feet were, not where
        they are: planned from it, the plan's start would be refused by the robot.
        """
        deadline = time.monotonic() + self.config.gait_state_wait_s
        while not self.stop_event.is_set():
            gait = self.gait_state.get()
            fresh = time.monotonic() - self.gait_state.received_at <= \
                self.config.gait_state_max_age_s
            if gait is not None and fresh:
                return gait
            if time.monotonic() >= deadline:
                break
            self.alive("planning")
            self.stop_event.wait(0.02)
        return None

    def _wait_for_map(self) -> str:
        if self.file_map is not None:
            return ""
        deadline = time.monotonic() + self.config.frames_timeout_s
        while self.stats["frames_fused"] < self.config.min_frames:
            if time.monotonic() > deadline or self.stop_event.is_set():
                return (f"only {self.stats['frames_fused']} depth frames fused "
                        f"(need {self.config.min_frames})")
            self.alive("planning")
            self.stop_event.wait(0.05)
        return ""

    def handle_goal(self, goal: Goal) -> GoalReply:
        """Plan to ``goal`` from where the robot stands, send the plan, await the ack."""
        goal_id = goal.goal_id or uuid.uuid4().hex[:12]
        gait = self._wait_for_gait_state()
        if gait is None:
            return GoalReply(goal_id=goal_id, accepted=False,
                             reason="no recent GaitState: where the robot stands is unknown")
        status = self.status.get()
        # the gait sends its status at >= 2 Hz: one older than a second predates a cut link
        # or a restart and says nothing about now
        if status is not None and str(status.state) == "executing" and \
                time.monotonic() - self.status.received_at <= STATUS_MAX_AGE_S:
            return GoalReply(goal_id=goal_id, accepted=False, reason="busy: a plan is executing")
        problem = self._wait_for_map()
        if problem:
            return GoalReply(goal_id=goal_id, accepted=False, reason=problem)
        grid = self.planning_map()
        assert grid is not None
        left, right = np.asarray(gait.left_foot), np.asarray(gait.right_foot)
        if self.file_map is None:  # a map file is complete; a camera never sees under the feet
            grid = apply_safe_zone(grid, left.tolist(), right.tolist(),
                                   self.config.mapping.safe_zone)
        exploring = self.exploring
        if not grid.contains(goal.x, goal.y) and not exploring:
            return GoalReply(goal_id=goal_id, accepted=False,
                             reason=f"goal ({goal.x:.2f}, {goal.y:.2f}) is off the map")
        planner = Planner(grid, self.config.planner, self.capability)
        start = Stance(left=FootPose(*map(float, left)), right=FootPose(*map(float, right)),
                       support=self.config.planner.rrt.first_support)
        target = PlanGoal(goal.x, goal.y, goal.radius)
        with self.busy("planning", self.config.plan_stall_s):
            result, staged = self._plan_towards(planner, grid, start, target, None)
        self.check_jit(f"goal {goal_id}")
        if result.stats.capped:
            self.stats.add("plans_capped")
            self.log.warning("goal %s: the %.1f s wall-clock cap cut the search after %d "
                             "iterations (the plan depends on this machine's speed)", goal_id,
                             self.config.planner.anytime.time_cap, result.stats.iterations)
        plan_id = uuid.uuid4().hex[:12] if result.ok else ""
        self.tree_pub.put(self.tree_message(result, plan_id, goal_id))
        if not result.ok:
            self.stats.add("plans_failed")
            return GoalReply(goal_id=goal_id, accepted=False, reason=result.reason or "failed",
                             tree_size=result.stats.tree_size,
                             iterations=result.stats.iterations,
                             planning_time_ms=result.stats.time_ms)
        self.stats.add("plans")
        plan = plan_message(result, self.config.planner.foot, plan_id=plan_id,
                            goal_id=goal_id, timing=self.timing)
        self.log.info("plan %s: %d steps, tree %d, %.0f ms", plan_id, len(plan.footsteps),
                      result.stats.tree_size, result.stats.time_ms)
        ack = self._send(plan)
        accepted = ack is not None and ack.accepted
        reason = "" if accepted else (ack.reason if ack is not None
                                      else "the robot did not acknowledge the plan")
        if accepted:
            self._walk = Walk(goal_id=goal_id, goal=target, result=result, plan_id=plan_id,
                              staged=staged)
        return GoalReply(goal_id=goal_id, accepted=accepted, reason=reason, plan_id=plan_id,
                         steps=len(plan.footsteps), tree_size=result.stats.tree_size,
                         iterations=result.stats.iterations,
                         planning_time_ms=result.stats.time_ms)

    def _send(self, plan: FootstepPlan) -> PlanAck | None:
        """Publish ``plan`` and wait for the robot's PlanAck (None: none came)."""
        with self.ack_event:  # armed before the plan goes out: its ack may come at once
            self._awaited_plan, self._ack = plan.plan_id, None
        self.plan_pub.put(plan)
        return self._await_ack(plan.plan_id)

    def _message(self, result: PlanResult, goal_id: str) -> FootstepPlan:
        """A plan result as the FootstepPlan message the gait executes."""
        return plan_message(result, self.config.planner.foot, plan_id=uuid.uuid4().hex[:12],
                            goal_id=goal_id, timing=self.timing)

    # --- walking: staging, replanning ----------------------------------------------------
    def _plan_towards(self, planner: Planner, grid: GridMap, start: Stance, goal: PlanGoal,
                      previous: tuple[PlanResult, int] | None) -> tuple[PlanResult, bool]:
        """A plan to ``goal``, or (exploring) to the staging point nearest to it; staged?

        ``previous`` (plan, steps done) replans from that plan's stance, keeping the
        part of its tree that still holds (``Planner.replan``).
        """
        seed = self.config.seed
        if np.isfinite(grid.height_at(goal.x, goal.y)):
            if previous is not None:
                result = planner.replan(previous[0], previous[1], goal, seed=seed)
            else:
                result = planner.plan(start, goal, seed=seed)
            if result.ok or not self.exploring:
                return result, False
        elif not self.exploring:
            return planner.plan(start, goal, seed=seed), False
        mx, my = start.midpoint
        field = distance_to_goal(grid, goal.x, goal.y, self.config.planner.feasibility.dz_max)
        self._field = field  # the staging decision's field, for _progresses
        stager = Planner(grid, self._staging_config, self.capability)
        tried: PlanResult | None = None
        excluded: list[tuple[float, float]] = []
        for _ in range(self.config.replan.staging_candidates):
            point = staging_point(field, mx, my, self.config.replan.staging_reach,
                                  excluded=excluded)
            if point is None:
                break
            tried = stager.plan(start, PlanGoal(point[0], point[1], 0.10), seed=seed)
            self.log.info("goal (%.2f, %.2f) not reachable on the known map: staging at "
                          "(%.2f, %.2f), %.2f m left from there: %s", goal.x, goal.y,
                          point[0], point[1], field.at(*point),
                          "planned" if tried.ok else "no plan")
            if tried.ok:
                self.stats.add("stages")
                return tried, True
            excluded.append(point)
        if tried is None:
            tried = planner.plan(start, goal, seed=seed)  # fails: the reason says why
        return tried, False

    @property
    def exploring(self) -> bool:
        """Goals beyond the known map are walked to in stages.

        Only on a map from depth: a map file is the whole world.
        """
        return (self.config.replan.enabled and self.config.replan.explore
                and self.file_map is None)

    def estimated_feet(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Where the robot's soles are now by its own estimate, (x, y, z, yaw) each."""
        with self.pose_lock:
            newest = self.poses.newest_pose_s
            try:
                pose = self.poses.lookup(newest)
            except ExtrapolationError:
                return None
        torso = Placement(pose.position, quaternion_matrix(pose.quaternion))
        frames = self.body.torso_frames(pose.joints)
        return (in_world(torso, frames["left"]).xyz_yaw(),
                in_world(torso, frames["right"]).xyz_yaw())

    def follow(self, walk: Walk) -> None:
        """Follow the walk to its end, replanning from a stance ahead when it is called for.

        At each landing (the gait's first double support after a step): with
        ``replan.on_landing``, when the landed foot is more than
        ``replan.landing_tolerance`` from its plan (by the robot's estimate); when
        the remaining steps break R1-R3 or the capability on
        the map as it is now, or when the plan walked is a staging plan, a plan from
        the stance ``replan.lead_steps`` steps ahead is made, sent and (if the gait
        switches to it) followed instead. A new goal ends the following.
        """
        config = self.config.replan
        seen = -1
        replans = 0
        while not self.stop_event.is_set() and len(self.goals) == 0:
            self.alive("planning")
            self.stop_event.wait(0.02)
            status, gait = self.status.get(), self.gait_state.get()
            if status is None or gait is None:
                continue
            if time.monotonic() - self.status.received_at > WALK_LOST_S:
                self.log.warning("goal %s: no ExecutionStatus for %.0f s: no longer following "
                                 "the walk", walk.goal_id, WALK_LOST_S)
                return
            if status.plan_id == walk.plan_id and str(status.state) != "executing":
                if str(status.state) == "done" and walk.staged and replans < config.max_replans:
                    replans += 1
                    if not self._next_stage(walk):
                        return
                    seen = -1
                    continue
                return
            if gait.plan_id != walk.plan_id or gait.step_index < 0:
                continue  # the switch shows once the new plan's first step lifts
            if str(gait.support) != "double" or gait.step_index <= seen:
                continue
            seen = gait.step_index
            if replans >= config.max_replans:
                continue
            reason, shift = self._replan_reason(walk, gait.step_index)
            if reason:
                replans += 1
                if self._replan(walk, gait.step_index, reason, shift):
                    seen = -1

    def _replan_reason(self, walk: Walk, landed: int) -> tuple[str, np.ndarray | None]:
        """Why the walk needs a new plan after step ``landed`` ('' when it does not)."""
        steps = walk.result.footsteps
        step = steps[landed]
        feet = self.estimated_feet() if self.config.replan.on_landing else None
        if feet is not None:
            got = feet[0] if step.side == "left" else feet[1]
            offset = got[:2] - np.array([step.x, step.y])
            if float(np.linalg.norm(offset)) > self.config.replan.landing_tolerance:
                return (f"step {landed} landed {1e3 * float(np.linalg.norm(offset)):.0f} mm "
                        "from its plan"), offset
        if walk.staged:
            return "staging plan: the map has grown", None
        keep = min(landed + self.config.replan.lead_steps, len(steps))
        grid = self.planning_map()
        if grid is None or keep >= len(steps):
            return "", None
        planner = Planner(grid, self.config.planner, self.capability)
        broken = planner.check_footsteps(walk.result.stance_after(keep), steps[keep:])
        if broken >= 0:
            return f"step {keep + broken} breaks R1-R3 on the new map", None
        return "", None

    def _replan(self, walk: Walk, landed: int, reason: str, shift: np.ndarray | None) -> bool:
        """Plan from the stance ``lead_steps`` after ``landed``, send it; True if switched."""
        started = time.monotonic()
        keep = min(landed + self.config.replan.lead_steps, len(walk.result.footsteps))
        grid = self.planning_map()
        gait = self.gait_state.get()
        if grid is None or gait is None:
            return False
        grid = apply_safe_zone(grid, list(map(float, gait.left_foot)),
                               list(map(float, gait.right_foot)), self.config.mapping.safe_zone)
        start = walk.result.stance_after(keep)
        # the feet will stand there: whatever the map shows within a sole (and 2 cm
        # around it: the edges of the robot's own feet, seen as it walked) is the foot
        zone = self.config.mapping.safe_zone
        soles = dataclasses.replace(zone, sole_length=zone.sole_length + 0.04,
                                    sole_width=zone.sole_width + 0.04, behind=0.0,
                                    ahead=0.0, side=0.0)
        grid = apply_safe_zone(grid, start.left.as_array().tolist(),
                               start.right.as_array().tolist(), soles)
        planner = Planner(grid, self.config.planner, self.capability)
        previous: tuple[PlanResult, int] | None = (walk.result, keep)
        if shift is not None:  # where the feet will be by the estimate, not by the plan
            dx, dy = float(shift[0]), float(shift[1])
            start = Stance(left=FootPose(start.left.x + dx, start.left.y + dy, start.left.z,
                                         start.left.yaw),
                           right=FootPose(start.right.x + dx, start.right.y + dy,
                                          start.right.z, start.right.yaw),
                           support=start.support)
            previous = None
        with self.busy("planning", self.config.plan_stall_s):
            result, staged = self._plan_towards(planner, grid, start, walk.goal, previous)
        if not result.ok or not result.footsteps:
            self.stats.add("replans_failed")
            self.log.info("goal %s: replan after step %d (%s) found no plan: %s", walk.goal_id,
                          landed, reason, result.reason or "the stance ahead is already there")
            return False
        if walk.staged and staged and not self._progresses(walk, result, grid):
            return False
        plan = self._message(result, walk.goal_id)
        self.tree_pub.put(self.tree_message(result, plan.plan_id, walk.goal_id))
        ack = self._send(plan)
        latency_ms = 1e3 * (time.monotonic() - started)
        if ack is None or not ack.accepted:
            self.stats.add("replans_refused")
            self.log.info("goal %s: replan after step %d (%s) refused: %s", walk.goal_id,
                          landed, reason, ack.reason if ack is not None else "no answer")
            return False
        self.stats.add("replans")
        self.stats.raise_to("replan_latency_ms_max", round(latency_ms))
        self.log.info("goal %s: replan %s after step %d (%s): %d steps from step %d, "
                      "latency %.0f ms%s", walk.goal_id, plan.plan_id, landed, reason,
                      len(plan.footsteps), keep, latency_ms, " (staged)" if staged else "")
        walk.result, walk.plan_id, walk.staged = result, plan.plan_id, staged
        return True

    def _progresses(self, walk: Walk, result: PlanResult, grid: GridMap) -> bool:
        """Whether a new staging plan ends nearer to the goal than the one walked."""
        field = self._field if self._field is not None else distance_to_goal(
            grid, walk.goal.x, walk.goal.y, self.config.planner.feasibility.dz_max)
        old = field.at(*walk.result.stance_after(len(walk.result.footsteps)).midpoint)
        new = field.at(*result.stance_after(len(result.footsteps)).midpoint)
        return new < old - self.config.replan.staging_progress

    def _next_stage(self, walk: Walk) -> bool:
        """The staging plan is walked: plan again from where the robot stands; False: stop."""
        gait = self._wait_for_gait_state()
        grid = self.planning_map()
        if gait is None or grid is None:
            return False
        left, right = np.asarray(gait.left_foot), np.asarray(gait.right_foot)
        grid = apply_safe_zone(grid, left.tolist(), right.tolist(),
                               self.config.mapping.safe_zone)
        planner = Planner(grid, self.config.planner, self.capability)
        start = Stance(left=FootPose(*map(float, left)), right=FootPose(*map(float, right)),
                       support=self.config.planner.rrt.first_support)
        with self.busy("planning", self.config.plan_stall_s):
            result, staged = self._plan_towards(planner, grid, start, walk.goal, None)
        if not result.ok or not result.footsteps:
            self.log.info("goal %s: no plan on from the staging point: %s", walk.goal_id,
                          result.reason)
            return False
        plan = self._message(result, walk.goal_id)
        self.tree_pub.put(self.tree_message(result, plan.plan_id, walk.goal_id))
        ack = self._send(plan)
        if ack is None or not ack.accepted:
            self.log.info("goal %s: next stage refused: %s", walk.goal_id,
                          ack.reason if ack is not None else "no answer")
            return False
        self.log.info("goal %s: next stage %s: %d steps%s", walk.goal_id, plan.plan_id,
                      len(plan.footsteps), " (staged)" if staged else "")
        walk.result, walk.plan_id, walk.staged = result, plan.plan_id, staged
        return True

    def _await_ack(self, plan_id: str) -> PlanAck | None:
        """The robot's PlanAck for ``plan_id``; None after ``ack_timeout_s`` or on stop."""
        deadline = time.monotonic() + self.config.ack_timeout_s
        with self.ack_event:
            try:
                while self._ack is None or self._ack.plan_id != plan_id:
                    remaining = deadline - time.monotonic()
                    if remaining <= 0 or self.stop_event.is_set():
                        return None
                    self.ack_event.wait(min(remaining, IDLE_BEAT_S))
                    self.alive("planning")
                return self._ack
            finally:
                self._awaited_plan, self._ack = "", None

    @staticmethod
    def tree_message(result: PlanResult, plan_id: str, goal_id: str) -> PlannerTree:
        """The planner tree as a message (vertices, parents, solution path)."""
        tree = result.tree
        # The first N vertices form a tree on their own (parents come first): an A*
        # search can outgrow the message's cap, and the viewer needs no more.
        n = min(tree.count, MAX_TREE_VERTICES)
        support, swing = tree.support[:n], tree.swing[:n]
        left_is_support = tree.support_left[:n].astype(bool)[:, None]
        left = np.where(left_is_support, support, swing)
        right = np.where(left_is_support, swing, support)
        heading = np.arctan2(np.sin(left[:, 3]) + np.sin(right[:, 3]),
                             np.cos(left[:, 3]) + np.cos(right[:, 3]))
        mid = np.column_stack([0.5 * (left[:, :3] + right[:, :3]), heading])
        return PlannerTree(plan_id=plan_id, goal_id=goal_id, midpoints=mid, left_feet=left,
                           right_feet=right, parents=tree.parent[:n].astype(np.int32),
                           path=np.asarray([v for v in result.vertices if v < n],
                                           dtype=np.int32))


__all__ = ["PlannerDaemon", "PlannerDaemonConfig"]
