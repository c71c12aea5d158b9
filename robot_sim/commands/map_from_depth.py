"""Build a map from simulated depth: ``stairs map --scenario FILE --out MAP.npz [--frames N]``.

No daemons: the scenario's terrain is rendered by the simulated Xtion
(``robot_sim.camera``) from the head of a NAO standing at the scenario's
start; the camera pose comes from the robot's kinematics (``robot_sim.estimator``,
as the planner daemon would get it), not from ground truth. Frames are fused
at 30 Hz time stamps with the visibility clean-up at its configured rate;
the deterministic map then gets the safe zone under the feet (thesis 2.3) and
is written as a DESIGN 4.1 ``.npz``.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from protocol.errors import InputError
from protocol.mapfile import save_map
from protocol.scenario import load_scenario
from robot_sim import model
from robot_sim.camera import ScenarioCamera, XtionCamera
from robot_sim.estimator import LegOdometry
from runtime.config import load_config
from runtime.mapping import (
    CameraIntrinsics,
    CameraPose,
    ElevationMapper,
    MappingConfig,
    apply_safe_zone,
    visibility_cleanup,
)

FRAME_RATE = 30.0  # [Hz] Xtion VGA
HEAD_PITCH_LIMITS = (-38.5, 29.5)  # [deg] NAO HeadPitch range (positive looks down)


def add_arguments(parser: argparse.ArgumentParser, name: str) -> None:
    """Declare the ``stairs map`` options."""
    parser.add_argument("--scenario", required=True, help="scenario TOML (DESIGN 4.2)")
    parser.add_argument("--out", required=True, help="map file to write (.npz, DESIGN 4.1)")
    parser.add_argument("--frames", type=int, default=10, help="depth frames to fuse (default 10)")
    parser.add_argument("--camera-resolution", choices=("vga", "qvga"), default="vga",
                        help="depth image size (default vga, 640 x 480)")
    parser.add_argument("--head-pitch", type=float, default=0.0,
                        help="NAO HeadPitch [deg], positive looks down (default 0)")
    parser.add_argument("--seed", type=int, default=0, help="camera noise seed (default 0)")
    parser.add_argument("--no-noise", action="store_true", help="ideal depth (range-limited)")
    parser.add_argument("--no-safe-zone", action="store_true",
                        help="leave the unseen cells under the feet unknown")
    parser.add_argument("--config", default=None, help="mapping configuration TOML")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a mapping parameter (repeatable)")


def _check(args: argparse.Namespace) -> None:
    if not 1 <= args.frames <= 10_000:
        raise InputError(f"must be in 1..10000, got {args.frames}", field="--frames")
    lo, hi = HEAD_PITCH_LIMITS
    if not (math.isfinite(args.head_pitch) and lo <= args.head_pitch <= hi):
        raise InputError(f"must be in [{lo}, {hi}] deg, got {args.head_pitch}",
                         field="--head-pitch")


def run(args: argparse.Namespace) -> int:
    """Render, fuse, clean up, add the safe zone, write the map; return the exit code."""
    _check(args)
    scenario = load_scenario(args.scenario)
    x, y, yaw = scenario.start
    overrides = [f"resolution={scenario.map_resolution}", f"position_x={x}",
                 f"position_y={y}", *args.set]
    config = load_config(MappingConfig, args.config, overrides)
    mapper = ElevationMapper(config)

    q = model.STAND_POSTURE.copy()
    q[model.joint_index("HeadPitch")] = math.radians(args.head_pitch)
    odometry = LegOdometry.at_start(scenario, q)
    level = np.array([0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)])
    sim_pose = odometry.update(q, level, {"left": 1.0, "right": 1.0})
    pose = CameraPose(sim_pose.rotation, sim_pose.position)

    camera = XtionCamera(resolution=args.camera_resolution, seed=args.seed,
                         noise=not args.no_noise)
    k = camera.intrinsics
    intrinsics = CameraIntrinsics(k.fx, k.fy, k.cx, k.cy, k.width, k.height)
    cleanup_every = max(1, round(FRAME_RATE / config.visibility_cleanup_rate))
    started = time.perf_counter()
    fuse_ms: list[float] = []
    with ScenarioCamera(scenario, camera) as world:
        for i in range(args.frames):
            stamp = i / FRAME_RATE
            frame = world.capture(sim_pose, stamp)
            tic = time.perf_counter()
            mapper.add_depth_frame(frame.depth_mm, intrinsics, pose, stamp)
            if config.enable_visibility_cleanup and (i + 1) % cleanup_every == 0:
                mapper.apply_visibility_cleanup(visibility_cleanup(
                    mapper.visibility_snapshot(stamp)))
            fuse_ms.append(1e3 * (time.perf_counter() - tic))
    grid = mapper.grid_map()
    known = int(np.isfinite(grid.elevation).sum())
    if not args.no_safe_zone:
        left, right = odometry.anchors["left"], odometry.anchors["right"]
        grid = apply_safe_zone(grid, left.tolist(), right.tolist(), config.safe_zone)
    save_map(args.out, grid)
    ny, nx = grid.shape
    print(f"{args.out}: {nx} x {ny} cells of {grid.resolution} m, {args.frames} frames "
          f"({k.width}x{k.height}) fused in {float(np.median(fuse_ms)):.1f} ms/frame "
          f"(median), "
          f"{known} cells seen, {int(np.isfinite(grid.elevation).sum())} known with the "
          f"safe zone, {time.perf_counter() - started:.1f} s")
    return 0
