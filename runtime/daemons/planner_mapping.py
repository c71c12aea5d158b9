"""The planner daemon's map: depth frames fused on the mapping thread, the visibility clean-up.

Depth frames are placed by the robot's own estimate: the gait's BasePose and
the head joints of the RobotState at the frame's capture stamp (robot clock),
from a short history (:mod:`runtime.estimation.pose_buffer`); the map's
horizontal variances grow with the pose covariance, and the robot's own feet
and legs are left out (:mod:`runtime.mapping.self_filter`).

The mapping thread fuses the newest DepthFrame (older queued frames are skipped
and counted) and publishes the fused map at ``mapping.fused_map_rate``; the
clean-up thread ray-traces a snapshot of the map at
``mapping.visibility_cleanup_rate`` and clears the cells seen through.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from protocol import DepthFrame, ElevationMap, Envelope, InputError, RobotState, decode, encode
from protocol.mapfile import GridMap
from protocol.messages import BasePose
from runtime.capability import StepTiming
from runtime.daemons.base import BusDaemon
from runtime.daemons.counters import SharedCounters
from runtime.daemons.planner_config import PlannerDaemonConfig
from runtime.estimation.body_frames import BodyFrames, Placement, in_world, quaternion_matrix
from runtime.estimation.pose_buffer import ExtrapolationError, PoseBuffer, StampedPose
from runtime.mapping.grid import RawMap
from runtime.mapping.mapper import ElevationMapper, grid_map_of
from runtime.mapping.motion import MotionUncertainty
from runtime.mapping.new_obstacles import fill_shadows_of_new_obstacles, stale_cells
from runtime.mapping.projection import CameraIntrinsics, CameraPose
from runtime.mapping.safe_zone import apply_safe_zone
from runtime.mapping.self_filter import FootBox
from runtime.mapping.shadows import fill_shadows
from runtime.mapping.visibility import visibility_cleanup

IDLE_BEAT_S = 0.1  # [s] longest a waiting worker goes without reporting progress
CLEANUP_STALL_S = 5.0  # [s] one visibility clean-up (tens of ms on a 4 m map) past this: hung


class DepthMapping(BusDaemon):
    """The planner daemon's mapping and clean-up threads (a part of ``PlannerDaemon``)."""

    # the daemon's state this part reads and sets (runtime.daemons.planner.PlannerDaemon)
    config: PlannerDaemonConfig
    stats: SharedCounters
    mapper: ElevationMapper
    map_lock: threading.Lock
    file_map: GridMap | None  # the configured map file (map_source = "file")
    poses: PoseBuffer  # the robot's recent poses and joint angles on its clock
    pose_lock: threading.Condition
    body: BodyFrames
    motion: MotionUncertainty
    timing: StepTiming  # the robot's control tick times BasePose and RobotState ticks
    depth: Any  # Latest[DepthFrame]
    gait_state: Any  # Latest[GaitState]
    map_pub: Any  # TypedPublisher[ElevationMap]
    _frames_seen: int
    newest_fused: tuple[float, float]  # [s, monotonic] the newest fused frame arrived, fused
    check_jit: Callable[[str], None]
    _published: GridMap | None = None  # the map last published (fused_map_rate)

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
        if config.new_obstacle_jump > 0.0:  # what a box moved in hides (no frame here has one)
            heights, stale = stale_cells(mapper.raw, 1.0, config.scanning_duration)
            fill_shadows_of_new_obstacles(
                mapper.raw, (heights - 2.0 * config.new_obstacle_jump, stale),
                np.array([0.0, 0.0, 0.5]), 1.0, config.new_obstacle_jump,
                config.new_obstacle_shadow, config.new_obstacle_hidden_height,
                config.scanning_duration, config.min_horizontal_variance_value)
        grid = grid_map_of(mapper.snapshot())
        ElevationMap.from_grid(grid)
        feet = ([0.0, 0.055, 0.0, 0.0], [0.0, -0.055, 0.0, 0.0])
        return apply_safe_zone(grid, feet[0], feet[1], config.safe_zone)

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

    def _mapping_loop(self) -> None:
        next_publish = 0.0
        period = 1.0 / self.config.mapping.fused_map_rate
        while not self.stop_event.is_set():
            self.alive("mapping")
            if self.config.map_source == "depth" and self.depth.wait(0.1):
                received = self.depth.received
                received_at = self.depth.received_at
                frame = self.depth.take()
                self.stats.add("frames_skipped", max(0, received - self._frames_seen - 1))
                self._frames_seen = received
                if frame is not None:
                    self._fuse(frame, received_at)
            elif self.config.map_source == "file":
                self.stop_event.wait(0.1)
            now = time.monotonic()
            if now >= next_publish:
                next_publish = now + period
                grid = self.current_map()
                if grid is not None:
                    self._published = grid
                    self.map_pub.put(ElevationMap.from_grid(grid))
                self.check_jit("mapping")

    def _fuse(self, frame: DepthFrame, received_at: float = 0.0) -> None:
        """Fuse one frame into the map; ``received_at`` [s, monotonic] when it arrived."""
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
            # the newest frame in the map: (arrived, fused) [s, monotonic], for replan latencies
            self.newest_fused = (received_at or time.monotonic(), time.monotonic())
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

    def window_map(self, x_lo: float, x_hi: float, y_lo: float, y_hi: float) -> GridMap | None:
        """The planning map over a world window [m] only (fused, its shadows filled).

        What the block watch checks at each landing, around the steps left: the
        whole map's fusion costs hundreds of milliseconds on a loaded host, in which
        the robot walks on, and the map published at ``fused_map_rate`` is up to a
        second older still (the cut came too late). Cells within the fusion's
        neighbourhood of the window's edge may differ from the whole map's.
        """
        if self.file_map is not None:
            return self.file_map
        if self.stats["frames_fused"] == 0:
            return None
        with self.map_lock:
            raw = self.mapper.raw
            res = raw.resolution
            ny, nx = raw.shape
            ix0 = max(0, int(np.floor((x_lo - raw.origin[0]) / res)))
            ix1 = min(nx, int(np.ceil((x_hi - raw.origin[0]) / res)))
            iy0 = max(0, int(np.floor((y_lo - raw.origin[1]) / res)))
            iy1 = min(ny, int(np.ceil((y_hi - raw.origin[1]) / res)))
            if ix1 <= ix0 or iy1 <= iy0:
                return None
            rows = (np.arange(iy0, iy1) + int(raw.start[0])) % ny
            cols = (np.arange(ix0, ix1) + int(raw.start[1])) % nx
            layers = raw.data[:, rows[:, None], cols[None, :]]  # a copy, logical order
            origin = raw.origin + res * np.array([ix0, iy0], dtype=np.float64)
        window = RawMap((iy1 - iy0, ix1 - ix0), res, origin)
        window.data[...] = layers
        grid = grid_map_of(window)
        if self.config.fill_shadows == 0:
            return grid
        return fill_shadows(grid, self.config.fill_shadows)

    def published_map(self) -> GridMap | None:
        """The map as last published (``mapping.fused_map_rate``), its shadows filled.

        What the block watch checks at each landing: the map plans are made on
        (the raw map's cells differ from it by the neighbours' fusion: plans made
        on one broke on the other), without fusing the whole map once more
        (hundreds of milliseconds on a loaded host, in which the robot walks on).
        """
        if self.file_map is not None:
            return self.file_map
        grid = self._published
        if grid is None or self.config.fill_shadows == 0:
            return grid
        return fill_shadows(grid, self.config.fill_shadows)

    def planning_map(self) -> GridMap | None:
        """The map plans are made on: the current map, its short step-down shadows filled."""
        grid = self.current_map()
        if grid is None or self.file_map is not None or self.config.fill_shadows == 0:
            return grid
        return fill_shadows(grid, self.config.fill_shadows)


__all__ = ["CLEANUP_STALL_S", "IDLE_BEAT_S", "DepthMapping"]
