"""The elevation mapper: depth frames in, elevation maps out (pure: stamps are arguments).

Typical use (the planner daemon wraps exactly this)::

    mapper = ElevationMapper(MappingConfig())
    mapper.follow(robot_x, robot_y)                  # robot-centric: slide the map
    report = mapper.add_depth_frame(depth_mm, intrinsics, camera_pose, stamp_s)
    ...
    snapshot = mapper.visibility_snapshot(stamp_s)   # 1 Hz, cheap copy
    result = visibility_cleanup(snapshot)            # in a worker thread
    mapper.apply_visibility_cleanup(result)
    grid = mapper.grid_map()                         # DESIGN 4.1 GridMap, or off the lock:
    grid = grid_map_of(mapper.snapshot())            #   copy under it, fuse outside it
    grid = apply_safe_zone(grid, left, right, mapper.config.safe_zone)

Bad input raises :class:`protocol.errors.InputError` naming the field before
anything is touched; a frame older than the newest one (beyond
``time_tolerance``) is dropped and counted. The map is never left half
updated: a frame is validated and projected completely before the first cell
changes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from protocol.errors import InputError
from protocol.mapfile import GridMap
from protocol.messages import DepthFrame, ElevationMap
from runtime.mapping.config import MappingConfig
from runtime.mapping.fused import FusedMap, fuse_map
from runtime.mapping.fusion import fuse_points, fuse_points_numpy
from runtime.mapping.grid import HVAR_X, HVAR_XY, HVAR_Y, TIME, VARIANCE, RawMap, clean_numpy
from runtime.mapping.new_obstacles import fill_shadows_of_new_obstacles, stale_cells
from runtime.mapping.projection import (
    CameraIntrinsics,
    CameraPose,
    MeasuredPoints,
    depth_to_points,
    depth_to_points_numpy,
)
from runtime.mapping.self_filter import FootBox, without_robot
from runtime.mapping.visibility import (
    SNAPSHOT_LAYERS,
    CleanupResult,
    VisibilitySnapshot,
)

BACKENDS = ("jit", "numpy")


@dataclass(frozen=True)
class FrameReport:
    """What happened to one depth frame.

    Attributes:
        accepted: Whether the frame was fused.
        reason: Why it was dropped ("" when accepted).
        points: Valid points after the pass-through [-].
        points_on_map: Points that fell on the map [-].
    """

    accepted: bool
    reason: str = ""
    points: int = 0
    points_on_map: int = 0


@dataclass
class MapperCounters:
    """Counts a daemon reports (frames fused, dropped stale, cells cleared)."""

    frames_fused: int = 0
    frames_dropped_stale: int = 0
    points_fused: int = 0
    cells_cleared_by_visibility: int = 0
    points_on_robot: int = 0
    cells_shadowed: int = 0  # given a new obstacle's height (runtime.mapping.new_obstacles)


class ElevationMapper:
    """Robot-centric or world-fixed elevation map built as elevation_mapping does.

    Args:
        config: Parameters (validated here).
        backend: "jit" (numba kernels, default) or "numpy" (the readable vectorised path).
    """

    def __init__(self, config: MappingConfig | None = None, backend: str = "jit") -> None:
        self.config = config or MappingConfig()
        self.config.validate()
        if backend not in BACKENDS:
            raise InputError(f"must be one of {list(BACKENDS)}, got {backend!r}", field="backend")
        self.backend = backend
        ny, nx = self.config.shape
        res = self.config.resolution
        center = np.array([self.config.position_x, self.config.position_y])
        origin = np.round((center - 0.5 * res * np.array([nx, ny])) / res) * res
        self.raw = RawMap((ny, nx), res, origin)
        self.counters = MapperCounters()
        self._initial_stamp: float | None = None
        self._last_stamp = -math.inf
        self._buffers: tuple[np.ndarray, np.ndarray] | None = None  # reused point buffers

    # -- time ---------------------------------------------------------------------------
    def _check_stamp(self, stamp: float) -> float:
        if isinstance(stamp, bool) or not isinstance(stamp, int | float | np.floating):
            raise InputError(f"must be a number of seconds, got {type(stamp).__name__}",
                             field="stamp")
        value = float(stamp)
        if not math.isfinite(value):
            raise InputError(f"must be finite, got {stamp}", field="stamp")
        return value

    def _scan_time(self, stamp: float) -> float:
        if self._initial_stamp is None:
            self._initial_stamp = stamp
        return stamp - self._initial_stamp

    # -- motion -------------------------------------------------------------------------
    def follow(self, x: float, y: float) -> tuple[int, int]:
        """Robot-centric: slide the map (whole cells) to centre it on the robot at (x, y).

        World-fixed maps do not move (returns (0, 0)). Only the rows/columns that
        wrap around are cleared; nothing is copied.
        """
        if not (math.isfinite(x) and math.isfinite(y)):
            raise InputError(f"must be finite, got ({x}, {y})", field="robot_position")
        if self.config.motion != "robot-centric":
            return 0, 0
        return self.raw.move_to(x, y)

    def add_motion_uncertainty(self, variance: float = 0.0, horizontal_x: float = 0.0,
                               horizontal_y: float = 0.0, horizontal_xy: float = 0.0) -> None:
        """Grow every cell's variances by the pose uncertainty (``ElevationMap::update``)."""
        values = (variance, horizontal_x, horizontal_y, horizontal_xy)
        if not all(math.isfinite(v) for v in values) or min(values[:3]) < 0.0:
            raise InputError(f"must be finite and non-negative, got {values}",
                             field="motion_uncertainty")
        for layer, value in zip((VARIANCE, HVAR_X, HVAR_Y, HVAR_XY), values, strict=True):
            self.raw.data[layer] += value
        cfg = self.config
        clean_numpy(self.raw.data, cfg.min_variance, cfg.max_variance,
                    cfg.min_horizontal_variance_value, cfg.max_horizontal_variance)

    # -- measurements -------------------------------------------------------------------
    def project(self, depth: np.ndarray, intrinsics: CameraIntrinsics, pose: CameraPose,
                orientation_covariance: npt.ArrayLike | None = None) -> MeasuredPoints:
        """Depth image -> map-frame points with height variances (no map change)."""
        points = self._project(depth, intrinsics, pose, orientation_covariance)
        return MeasuredPoints(points.xyz.copy(), points.variance.copy())

    def _project(self, depth: np.ndarray, intrinsics: CameraIntrinsics, pose: CameraPose,
                 orientation_covariance: npt.ArrayLike | None) -> MeasuredPoints:
        """As :meth:`project`, but into buffers reused by the next frame (no allocation)."""
        if not isinstance(intrinsics, CameraIntrinsics):
            raise InputError("must be CameraIntrinsics", field="intrinsics")
        if not isinstance(pose, CameraPose):
            raise InputError("must be CameraPose", field="pose")
        if self.backend == "numpy":
            return depth_to_points_numpy(depth, intrinsics, pose, self.config.sensor,
                                         orientation_covariance)
        size = intrinsics.width * intrinsics.height
        if self._buffers is None or self._buffers[1].shape[0] < size:
            self._buffers = (np.empty((size, 3)), np.empty(size))
        return depth_to_points(depth, intrinsics, pose, self.config.sensor,
                               orientation_covariance, self._buffers)

    def add_depth_frame(self, depth: np.ndarray, intrinsics: CameraIntrinsics,
                        pose: CameraPose, stamp: float,
                        orientation_covariance: npt.ArrayLike | None = None,
                        robot_feet: list[FootBox] | None = None) -> FrameReport:
        """Fuse one depth frame (uint16 mm) seen from ``pose`` at time ``stamp`` [s].

        Points on ``robot_feet`` (the robot's own feet and legs) are left out.
        """
        stamp = self._check_stamp(stamp)
        if stamp < self._last_stamp - self.config.time_tolerance:
            self.counters.frames_dropped_stale += 1
            return FrameReport(False, f"stale: {stamp:.6f} s is older than the newest frame "
                                      f"{self._last_stamp:.6f} s")
        points = self._project(depth, intrinsics, pose, orientation_covariance)
        if robot_feet:
            points, dropped = without_robot(points, robot_feet)
            self.counters.points_on_robot += dropped
        return self._fuse(points, pose.translation, stamp)

    def add_points(self, points: MeasuredPoints, sensor_position: npt.ArrayLike,
                   stamp: float) -> FrameReport:
        """Fuse already projected points (e.g. from another sensor processor)."""
        stamp = self._check_stamp(stamp)
        xyz = np.asarray(points.xyz, dtype=np.float64)
        var = np.asarray(points.variance, dtype=np.float64)
        if xyz.ndim != 2 or xyz.shape[1] != 3 or var.shape != (xyz.shape[0],):
            raise InputError(f"need xyz (N, 3) and variance (N,), got {xyz.shape} and "
                             f"{var.shape}", field="points")
        if not (np.isfinite(xyz).all() and np.isfinite(var).all()) or (var < 0).any():
            raise InputError("contain NaN, infinity or negative variance", field="points")
        sensor = np.asarray(sensor_position, dtype=np.float64)
        if sensor.shape != (3,) or not np.isfinite(sensor).all():
            raise InputError(f"must be 3 finite numbers, got {sensor}", field="sensor_position")
        if stamp < self._last_stamp - self.config.time_tolerance:
            self.counters.frames_dropped_stale += 1
            return FrameReport(False, "stale")
        return self._fuse(MeasuredPoints(xyz, var), sensor, stamp)

    def _fuse(self, points: MeasuredPoints, sensor: np.ndarray, stamp: float) -> FrameReport:
        scan_time = self._scan_time(stamp)
        fuse = fuse_points if self.backend == "jit" else fuse_points_numpy
        cfg = self.config
        before = (stale_cells(self.raw, scan_time, cfg.scanning_duration)
                  if cfg.new_obstacle_jump > 0.0 else None)
        hits = fuse(self.raw, points.xyz, points.variance, scan_time, sensor, self.config)
        if before is not None:  # what an object moved in hides takes its height
            self.counters.cells_shadowed += fill_shadows_of_new_obstacles(
                self.raw, before, sensor, scan_time, cfg.new_obstacle_jump,
                cfg.new_obstacle_shadow, cfg.new_obstacle_hidden_height, cfg.scanning_duration,
                cfg.min_horizontal_variance_value)
        self._last_stamp = max(self._last_stamp, stamp)
        self.counters.frames_fused += 1
        self.counters.points_fused += hits
        return FrameReport(True, "", len(points), hits)

    def add_depth_message(self, frame: DepthFrame, pose: CameraPose | None = None,
                          orientation_covariance: npt.ArrayLike | None = None,
                          robot_feet: list[FootBox] | None = None) -> FrameReport:
        """Fuse a ``protocol.messages.DepthFrame``.

        ``pose`` is where the camera was at the frame's capture stamp (a daemon looks
        it up in the robot's pose history, :mod:`runtime.estimation.pose_buffer`);
        without it, the pose the frame carries. ``orientation_covariance`` [3, 3]
        [rad^2] is that pose's world-frame rotation uncertainty: it grows each
        point's height variance (elevation_mapping's sensor processor).
        ``robot_feet``: where the robot's feet were then (its own legs are not terrain).
        """
        intrinsics = CameraIntrinsics(float(frame.fx), float(frame.fy), float(frame.cx),
                                      float(frame.cy), int(frame.width), int(frame.height))
        if pose is None:
            pose = CameraPose.from_position_quaternion(frame.camera_position,
                                                       frame.camera_orientation)
        stamp = int(frame.capture_stamp_ns) * 1e-9
        return self.add_depth_frame(np.asarray(frame.depth), intrinsics, pose, stamp,
                                    orientation_covariance, robot_feet)

    # -- visibility clean-up ------------------------------------------------------------
    def visibility_snapshot(self, stamp: float) -> VisibilitySnapshot:
        """Copy what the clean-up needs and reset the lowest-point layers (fast, O(cells))."""
        stamp = self._check_stamp(stamp)
        scan_time = self._scan_time(stamp)
        layers = np.stack([self.raw.logical(k) for k in SNAPSHOT_LAYERS])
        for k in SNAPSHOT_LAYERS[3:]:
            self.raw.data[k].fill(np.nan)
        return VisibilitySnapshot(layers, self.raw.origin.copy(), self.raw.resolution,
                                  scan_time, self.config.scanning_duration)

    def apply_visibility_cleanup(self, result: CleanupResult) -> int:
        """Clear the cells found by :func:`visibility_cleanup`; return how many were cleared.

        Cells are matched by world position, so the map may have moved since the
        snapshot; cells fused again after the snapshot are left alone.
        """
        if not math.isclose(result.resolution, self.raw.resolution):
            raise InputError("resolution differs from the map's", field="cleanup.resolution")
        shift = np.round((result.origin - self.raw.origin) / self.raw.resolution).astype(np.int64)
        iy = result.iy + shift[1]
        ix = result.ix + shift[0]
        ny, nx = self.raw.shape
        on_map = (iy >= 0) & (iy < ny) & (ix >= 0) & (ix < nx)
        by, bx = self.raw.buffer_index(iy[on_map], ix[on_map])
        with np.errstate(invalid="ignore"):
            untouched = ~(self.raw.data[TIME, by, bx] > result.snapshot_time)
        valid = self.raw.valid()[by, bx] & untouched
        by, bx = by[valid], bx[valid]
        self.raw.data[0, by, bx] = np.nan  # elevation only, as elevation_mapping
        self.counters.cells_cleared_by_visibility += int(by.size)
        return int(by.size)

    # -- outputs ------------------------------------------------------------------------
    def snapshot(self) -> RawMap:
        """A copy of the raw map (a few ms): fuse it with :func:`grid_map_of` off the lock."""
        return self.raw.copy()

    def fused(self) -> FusedMap:
        """The deterministic map (h, h_min, h_max, variance) in logical order."""
        return fuse_map(self.raw)

    def grid_map(self, frame: str = "world") -> GridMap:
        """The deterministic map as a DESIGN 4.1 GridMap (min/max = the 95% bounds)."""
        return grid_map_of(self.raw, frame)

    def raw_grid_map(self, frame: str = "world") -> GridMap:
        """The raw (unfused) estimate as a GridMap, without neighbourhood weighting."""
        elev = self.raw.logical(0)
        var = self.raw.logical(VARIANCE)
        known = np.isfinite(elev) & np.isfinite(var)
        elev = np.where(known, elev, np.nan)
        return GridMap(elevation=elev.astype(np.float32), resolution=self.raw.resolution,
                       origin=self.raw.origin.copy(),
                       variance=np.where(known, var, np.nan).astype(np.float32), frame=frame)

    def message(self, frame: str = "world") -> ElevationMap:
        """The deterministic map as a ``protocol.messages.ElevationMap``."""
        return ElevationMap.from_grid(self.grid_map(frame))

    @property
    def memory_bytes(self) -> int:
        """Memory of the raw map layers [bytes]."""
        return self.raw.nbytes


def grid_map_of(raw: RawMap, frame: str = "world") -> GridMap:
    """The deterministic map of a raw map (e.g. a :meth:`ElevationMapper.snapshot`) as a GridMap.

    Fusion costs up to about 0.1 s on a full 4 m x 4 m map: a daemon takes the
    snapshot under its lock and fuses outside it, so frames keep being fused.
    """
    fused = fuse_map(raw)
    return GridMap(elevation=fused.elevation.astype(np.float32), resolution=raw.resolution,
                   origin=raw.origin.copy(), variance=fused.variance.astype(np.float32),
                   min=fused.lower.astype(np.float32), max=fused.upper.astype(np.float32),
                   frame=frame)
