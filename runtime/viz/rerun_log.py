"""Log the stack's data to a Rerun recording (file, live viewer, or both).

One :class:`RerunLog` owns one ``rr.RecordingStream`` (no global recording,
so tests and several bridges can coexist). Every method takes plain numpy
arrays or :class:`~protocol.mapfile.GridMap` so it serves the bus bridge and
offline tools alike. Everything is on the robot's ``sim_time`` timeline.
Entity paths:

- ``world/map``: elevation map as coloured points (unknown cells omitted)
- ``world/plan/footsteps``, ``world/plan/swing``: planned soles and swing paths
- ``world/planner/tree``: RRT tree edges between stance midpoints
- ``world/<robot name>``: the robot's URDF model (Rerun's loader, static);
  ``world/robot/joints``: its torso pose and joint transforms each state
- ``world/robot/com``, ``world/robot/zmp``, ``world/robot/feet``: gait state
- ``world/robot/skeleton``: joint-to-joint lines (hidden in the default layout)
- ``world/camera``: depth camera pose, pinhole and depth image
- ``plots/...``: time series (CoM/ZMP per axis, torso tilt, tick time)
- ``log``: text events (goal, plan, ack, status, falls)

The states that come at 50 Hz (the robot's joints and tilt, CoM, ZMP, feet
and their plots) are buffered (:mod:`runtime.viz.columns`) and sent a chunk
per entity by :meth:`RerunLog.flush` (the bridge calls it ten times a
second; a buffer also goes out by itself once it holds
:data:`FLUSH_TIMES`); :meth:`RerunLog.close` sends what is left.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import rerun as rr

from protocol.mapfile import GridMap
from runtime.viz.blueprint import SIM_TIMELINE, default_blueprint
from runtime.viz.columns import ColumnBuffer
from runtime.viz.robot_model import RobotModel

SOLE_SIZE = (0.15, 0.075)  # [m] NAO sole length, width (reference A5)
SOLE_THICKNESS = 0.005  # [m] drawn thickness of a footprint box
LEFT_COLOR = (60, 140, 230)
RIGHT_COLOR = (230, 120, 50)
COM_RADIUS, COM_COLOR = 0.012, (230, 60, 60)  # [m], RGB
ZMP_RADIUS, ZMP_COLOR = 0.008, (60, 60, 230)  # [m], RGB
FLUSH_TIMES = 50  # a buffered entity goes out once it holds this many states (1 s at 50 Hz)


def _height_colors(z: np.ndarray) -> np.ndarray:
    """Map heights to an RGB ramp (blue low, yellow high)."""
    if z.size == 0:
        return np.zeros((0, 3), dtype=np.uint8)
    lo, hi = float(np.min(z)), float(np.max(z))
    u = (z - lo) / max(hi - lo, 1e-6)
    rgb = np.stack([40 + 200 * u, 80 + 150 * u, 200 - 170 * u], axis=-1)
    return rgb.astype(np.uint8)


def _sole_half_size() -> list[float]:
    return [SOLE_SIZE[0] / 2, SOLE_SIZE[1] / 2, SOLE_THICKNESS / 2]


def _yaw_quaternions(yaw: np.ndarray) -> np.ndarray:
    """Quaternions (x, y, z, w) of rotations by ``yaw`` about z."""
    half = 0.5 * np.asarray(yaw, dtype=np.float64)
    zeros = np.zeros_like(half)
    return np.stack([zeros, zeros, np.sin(half), np.cos(half)], axis=-1)


class RerunLog:
    """A Rerun recording stream with the project's entity layout and default blueprint."""

    def __init__(self, application_id: str = "stairs", *, path: str | Path | None = None,
                 grpc_url: str | None = None, robot: RobotModel | None = None) -> None:
        self.stream = rr.RecordingStream(application_id)
        self.robot = robot
        self._sim_time = 0.0  # [s]
        sinks: list[rr.FileSink | rr.GrpcSink] = []
        if path is not None:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
            sinks.append(rr.FileSink(str(path)))
        if grpc_url is not None:
            sinks.append(rr.GrpcSink(grpc_url))
        if sinks:
            self.stream.set_sinks(*sinks)
        self.stream.send_blueprint(default_blueprint(robot.entity_path if robot else None))
        self.stream.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        for name, color in (("plots/com/x", (230, 60, 60)), ("plots/zmp/x", (250, 160, 160)),
                            ("plots/com/y", (60, 180, 60)), ("plots/zmp/y", (160, 230, 160)),
                            ("plots/com/z", (60, 60, 230)), ("plots/zmp/z", (160, 160, 250))):
            self.stream.log(name, rr.SeriesLines(colors=[color], names=[name.split("/", 1)[1]]),
                            static=True)
        self.stream.log("world/robot/com", rr.Points3D.from_fields(
            radii=COM_RADIUS, colors=COM_COLOR), static=True)
        self.stream.log("world/robot/zmp", rr.Points3D.from_fields(
            radii=ZMP_RADIUS, colors=ZMP_COLOR), static=True)
        self.stream.log("world/robot/feet/footsteps", rr.Boxes3D.from_fields(
            half_sizes=[_sole_half_size()] * 2, colors=[LEFT_COLOR, RIGHT_COLOR],
            labels=["0", "1"]), static=True)
        self._com = ColumnBuffer("world/robot/com", rr.Points3D.columns)
        self._zmp = ColumnBuffer("world/robot/zmp", rr.Points3D.columns)
        self._feet = ColumnBuffer("world/robot/feet/footsteps", rr.Boxes3D.columns,
                                  instances_per_row=2)
        self._series: dict[str, ColumnBuffer] = {}  # plots/<name> -> its buffer
        self._joints: ColumnBuffer | None = None
        if robot is not None:
            robot.tree.log_urdf_to_recording(self.stream)
            # one row per frame (the torso in the world, then each movable joint's child
            # link in its parent) at each time, the way a ROS /tf message carries them
            joints = robot.joints
            self._joints = ColumnBuffer(
                "world/robot/joints", rr.Transform3D.columns,
                rows_per_time=1 + len(joints.child_frames),
                fixed={"parent_frame": ["tf#/world", *joints.parent_frames],
                       "child_frame": [robot.root_frame, *joints.child_frames]},
                prepare=self._robot_frames)

    def _robot_frames(self, base_position: np.ndarray, base_quaternion: np.ndarray,
                      joint_values: np.ndarray) -> dict[str, np.ndarray]:
        """The robot's frames at each buffered state [states, ...]: torso first, then joints."""
        assert self.robot is not None
        translation, quaternion = self.robot.joints.transforms(joint_values)
        frames = 1 + translation.shape[1]
        return {"translation": np.concatenate([base_position[:, None], translation],
                                              axis=1).reshape(-1, 3),
                "quaternion": np.concatenate([base_quaternion[:, None], quaternion],
                                             axis=1).reshape(len(joint_values) * frames, 4)}

    def set_time(self, sim_time_s: float) -> None:
        """Set the ``sim_time`` timeline for what is logged next."""
        self._sim_time = float(sim_time_s)
        self.stream.set_time(SIM_TIMELINE, duration=self._sim_time)

    def log_map(self, grid: GridMap, max_points: int = 200_000) -> None:
        """Log known cells of an elevation map as coloured points."""
        xs, ys = grid.cell_centers()
        gx, gy = np.meshgrid(xs, ys)
        known = np.isfinite(grid.elevation)
        step = max(1, math.ceil(math.sqrt(known.sum() / max_points)))
        mask = known[::step, ::step]
        z = grid.elevation[::step, ::step][mask]
        points = np.stack([gx[::step, ::step][mask], gy[::step, ::step][mask], z], axis=-1)
        self.stream.log("world/map", rr.Points3D(points, colors=_height_colors(z),
                                                 radii=0.5 * grid.resolution * step))

    def log_footsteps(self, poses: np.ndarray, sides: Sequence[str],
                      swings: Sequence[np.ndarray] = (), path: str = "world/plan") -> None:
        """Log footstep soles (poses [n, 4] = x, y, z, yaw) and their swing paths."""
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 4)
        if poses.size:
            centers = poses[:, :3].copy()
            centers[:, 2] += SOLE_THICKNESS / 2
            half = np.tile(_sole_half_size(), (len(poses), 1))
            colors = [LEFT_COLOR if s == "left" else RIGHT_COLOR for s in sides]
            self.stream.log(f"{path}/footsteps", rr.Boxes3D(
                centers=centers, half_sizes=half, quaternions=_yaw_quaternions(poses[:, 3]),
                colors=colors, labels=[str(i) for i in range(len(poses))]))
        strips = [np.asarray(s, dtype=np.float64)[:, :3] for s in swings if len(s) > 1]
        if strips:
            self.stream.log(f"{path}/swing", rr.LineStrips3D(strips, radii=0.002,
                                                              colors=(200, 200, 200)))

    def log_tree(self, midpoints: np.ndarray, parents: np.ndarray) -> None:
        """Log the planner tree: edges between stance midpoints (parents[i] < 0 = root)."""
        midpoints = np.asarray(midpoints, dtype=np.float64).reshape(-1, 3)
        parents = np.asarray(parents, dtype=np.int64)
        edges = [np.stack([midpoints[p], midpoints[i]]) for i, p in enumerate(parents) if p >= 0]
        if edges:
            self.stream.log("world/planner/tree", rr.LineStrips3D(edges, radii=0.001,
                                                                   colors=(120, 200, 120)))

    def log_gait(self, com: np.ndarray, zmp: np.ndarray, left: np.ndarray,
                 right: np.ndarray) -> None:
        """Log CoM and ZMP [3] points, feet poses [4] (x, y, z, yaw) and their time series.

        Buffered: sent by :meth:`flush`.
        """
        com = np.asarray(com, dtype=np.float64)
        zmp = np.asarray(zmp, dtype=np.float64)
        t = self._sim_time
        self._com.add(t, positions=com[None])
        self._zmp.add(t, positions=zmp[None])
        feet = np.stack([np.asarray(left, dtype=np.float64), np.asarray(right, dtype=np.float64)])
        centers = feet[:, :3].copy()
        centers[:, 2] += SOLE_THICKNESS / 2
        self._feet.add(t, centers=centers, quaternions=_yaw_quaternions(feet[:, 3]))
        for axis, i in (("x", 0), ("y", 1), ("z", 2)):
            self.log_scalar(f"com/{axis}", com[i])
            self.log_scalar(f"zmp/{axis}", zmp[i])
        self._flush_full()

    def log_robot(self, base_position: np.ndarray, base_quaternion_xyzw: np.ndarray,
                  joint_names: list[str], joint_positions: np.ndarray) -> None:
        """Pose the URDF model: torso in the world [m], joint angles [rad] by name.

        One row per frame (the torso in the world, then each movable joint's
        child link in its parent), all on one entity at the present time, the
        way a ROS ``/tf`` topic carries them. Buffered: sent by :meth:`flush`.
        """
        robot = self.robot
        if robot is None or self._joints is None:
            return
        self._joints.add(self._sim_time,
                         base_position=np.asarray(base_position, dtype=np.float64),
                         base_quaternion=np.asarray(base_quaternion_xyzw, dtype=np.float64),
                         joint_values=robot.joints.values(joint_names, joint_positions))
        self._flush_full()

    def log_skeleton(self, segments: np.ndarray) -> None:
        """Log the robot's stick figure (segments [n, 2, 3], see viz.skeleton)."""
        self.stream.log("world/robot/skeleton", rr.LineStrips3D(
            list(np.asarray(segments, dtype=np.float64)), radii=0.006, colors=(90, 90, 90)))

    def log_scalar(self, name: str, value: float) -> None:
        """Log one value of the time series ``plots/<name>`` (buffered: sent by :meth:`flush`)."""
        series = self._series.get(name)
        if series is None:
            series = self._series[name] = ColumnBuffer(f"plots/{name}", rr.Scalars.columns)
        series.add(self._sim_time, scalars=float(value))
        if len(series) >= FLUSH_TIMES:
            series.flush(self.stream)

    def _buffers(self) -> list[ColumnBuffer]:
        out = [self._com, self._zmp, self._feet, *self._series.values()]
        return out if self._joints is None else [self._joints, *out]

    def _flush_full(self) -> None:
        for buffer in self._buffers():
            if len(buffer) >= FLUSH_TIMES:
                buffer.flush(self.stream)

    def flush(self) -> int:
        """Send every buffered state (a chunk per entity); return the chunks sent."""
        return sum(1 for buffer in self._buffers() if buffer.flush(self.stream))

    def log_camera(self, position: np.ndarray, quaternion_xyzw: np.ndarray,
                   fx: float, fy: float, cx: float, cy: float, depth_mm: np.ndarray | None,
                   ) -> None:
        """Log the depth camera's pose, pinhole model and (optionally) its depth image."""
        height, width = (depth_mm.shape if depth_mm is not None else (480, 640))
        self.stream.log("world/camera", rr.Transform3D(
            translation=np.asarray(position, dtype=np.float64),
            quaternion=rr.Quaternion(xyzw=np.asarray(quaternion_xyzw, dtype=np.float64))))
        self.stream.log("world/camera/image", rr.Pinhole(
            focal_length=[fx, fy], principal_point=[cx, cy], width=width, height=height,
            camera_xyz=rr.ViewCoordinates.RDF))
        if depth_mm is not None:
            self.stream.log("world/camera/image/depth", rr.DepthImage(depth_mm, meter=1000.0))

    def log_text(self, text: str, level: str = "INFO") -> None:
        """Log one event line."""
        self.stream.log("log", rr.TextLog(text, level=level))

    def close(self) -> None:
        """Send the buffered states, flush and close the recording."""
        self.flush()
        self.stream.flush()
        self.stream.disconnect()
