"""Benchmark: one full 640x480 depth frame into a 4 m x 4 m elevation map at 1 cm.

Frames are simulated Xtion images (robot_sim.camera: noise, quantisation) of
stair-climbing-unknown seen from NAO's head; they are rendered before timing.
The timed step is ``ElevationMapper.add_depth_frame`` (projection with the
noise model + per-point fusion + variance clamp), the per-frame hot path. The
numba kernels are warmed up (and cached on disk) before timing, so compile
time is excluded. Beside it, in the same run: the pure-numpy path and a
straightforward per-point Python implementation (the same kernels run
uncompiled), whose ratio is ``speedup_vs_naive``.

Usage: python bench/mapping.py [--quick] [--length METRES]  (--length 8: an 8 m x 8 m map,
what a goal 4 m away needs)
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from protocol.scenario import load_scenario
from robot_sim.camera import ScenarioCamera, XtionCamera
from robot_sim.estimator import head_camera_pose
from runtime.mapping import (
    CameraIntrinsics,
    CameraPose,
    ElevationMapper,
    MappingConfig,
    visibility_cleanup,
)
from runtime.mapping.fusion import fuse_points_python
from runtime.mapping.projection import (
    _orientation_covariance,
    _sensor_array,
    project_kernel,
)
from runtime.mapping.self_filter import FootBox

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "config" / "scenarios" / "stair-climbing-unknown.toml"
FPS = 30.0


def percentile(values: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(values), q))


def naive_frame_ms(mapper: ElevationMapper, depth: np.ndarray, intr: CameraIntrinsics,
                   pose: CameraPose, rows: int) -> tuple[float, int, int]:
    """Per-point Python (uncompiled kernels) on the first ``rows`` image rows; ms, points."""
    sub = np.ascontiguousarray(depth[:rows])
    cfg = mapper.config
    tic = time.perf_counter()
    out_xyz = np.empty((sub.size, 3))
    out_var = np.empty(sub.size)
    n = project_kernel.py_func(sub, intr.fx, intr.fy, intr.cx, intr.cy, pose.rotation,
                               pose.translation, _orientation_covariance(None),
                               _sensor_array(cfg.sensor), out_xyz, out_var)
    fuse_points_python(mapper.raw, out_xyz[:n], out_var[:n], 0.0, pose.translation, cfg)
    return 1e3 * (time.perf_counter() - tic), int(n), int(sub.size)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short run")
    parser.add_argument("--length", type=float, default=4.0,
                        help="map side [m] (default 4, the shipped map)")
    parser.add_argument("--self-filter", action="store_true",
                        help="drop the points on the robot's feet and legs, as the planner "
                             "daemon does (runtime.mapping.self_filter)")
    args = parser.parse_args()
    repeats = 60 if args.quick else 300
    naive_rows = 60 if args.quick else 480

    scenario = load_scenario(SCENARIO)
    sim_pose = head_camera_pose(scenario)
    pose = CameraPose(sim_pose.rotation, sim_pose.position)
    with ScenarioCamera(scenario, XtionCamera(resolution="vga", seed=1)) as world:
        frames = [world.capture(sim_pose).depth_mm for _ in range(10)]
        k = world.camera.intrinsics
    intr = CameraIntrinsics(k.fx, k.fy, k.cx, k.cy, k.width, k.height)
    # 4 m x 4 m at 1 cm (or --length), robot-centric
    config = MappingConfig(length_x=args.length, length_y=args.length)
    points_per_frame = int(np.count_nonzero(frames[0]))
    x0, y0, yaw0 = scenario.start
    feet = ([FootBox(x0 - 0.055 * math.sin(yaw0) * s, y0 + 0.055 * math.cos(yaw0) * s, 0.0,
                     yaw0) for s in (1.0, -1.0)] if args.self_filter else None)

    results: dict[str, list[float]] = {}
    mappers = {}
    for backend, count in (("jit", repeats), ("numpy", max(10, repeats // 6))):
        mapper = ElevationMapper(config, backend=backend)
        mapper.add_depth_frame(frames[0], intr, pose, 0.0, robot_feet=feet)  # warm-up: loads kernels
        times = []
        for i in range(count):
            depth = frames[i % len(frames)]
            tic = time.perf_counter()
            mapper.add_depth_frame(depth, intr, pose, (i + 1) / FPS, robot_feet=feet)
            times.append(1e3 * (time.perf_counter() - tic))
        results[backend] = times
        mappers[backend] = mapper
    mapper = mappers["jit"]

    fuse_times, cleanup_times, snapshot_times = [], [], []
    for i in range(3 if args.quick else 10):
        tic = time.perf_counter()
        mapper.grid_map()
        fuse_times.append(1e3 * (time.perf_counter() - tic))
        tic = time.perf_counter()
        snapshot = mapper.visibility_snapshot((repeats + 1 + i) / FPS)
        snapshot_times.append(1e3 * (time.perf_counter() - tic))
        tic = time.perf_counter()
        mapper.apply_visibility_cleanup(visibility_cleanup(snapshot))
        cleanup_times.append(1e3 * (time.perf_counter() - tic))
        mapper.add_depth_frame(frames[i % len(frames)], intr, pose, (repeats + 1 + i) / FPS)

    naive = ElevationMapper(config)
    naive_ms, naive_points, naive_pixels = naive_frame_ms(naive, frames[0], intr, pose,
                                                          naive_rows)
    naive_full_ms = naive_ms * frames[0].size / naive_pixels  # per-pixel loop: linear

    jit_median = percentile(results["jit"], 50)
    grid_bytes = 4 * 4 * math.prod(config.shape)  # float32 elevation, variance, min, max
    figures = {
        "frame_median_ms": round(jit_median, 3),
        "frame_p99_ms": round(percentile(results["jit"], 99), 3),
        "frame_max_ms": round(max(results["jit"]), 3),
        "numpy_frame_median_ms": round(percentile(results["numpy"], 50), 3),
        "naive_frame_ms": round(naive_full_ms, 1),
        "speedup_vs_naive": round(naive_full_ms / jit_median, 1),
        "fused_map_median_ms": round(percentile(fuse_times, 50), 2),
        "visibility_snapshot_median_ms": round(percentile(snapshot_times, 50), 2),
        "visibility_cleanup_median_ms": round(percentile(cleanup_times, 50), 2),
        "points_per_frame": points_per_frame,
        "raw_map_memory_mb": round(mapper.memory_bytes / 2 ** 20, 2),
        "output_map_memory_mb": round(grid_bytes / 2 ** 20, 2),
        "frames_timed": len(results["jit"]),
    }
    ny, nx = config.shape
    print(f"mapping benchmark: {k.width}x{k.height} frame ({points_per_frame} valid pixels) "
          f"into {nx}x{ny} cells at {config.resolution} m")
    rows = [
        ("numba kernels (add_depth_frame)", f"{figures['frame_median_ms']:.2f}",
         f"{figures['frame_p99_ms']:.2f}", f"{len(results['jit'])} frames"),
        ("pure numpy (rounds)", f"{figures['numpy_frame_median_ms']:.2f}",
         f"{percentile(results['numpy'], 99):.2f}", f"{len(results['numpy'])} frames"),
        ("per-point Python (naive)", f"{naive_full_ms:.0f}", "-",
         f"one frame, {naive_points} points" if naive_pixels == frames[0].size else
         f"first {naive_rows} rows ({naive_points} points), scaled to the frame"),
        ("fused map (h, h_min, h_max)", f"{figures['fused_map_median_ms']:.1f}", "-",
         "at 1 Hz"),
        ("visibility clean-up (worker)", f"{figures['visibility_cleanup_median_ms']:.1f}", "-",
         f"snapshot {figures['visibility_snapshot_median_ms']:.2f} ms under the lock"),
    ]
    print(f"{'step':34s} {'median ms':>10s} {'p99 ms':>8s}  note")
    for name, med, p99, note in rows:
        print(f"{name:34s} {med:>10s} {p99:>8s}  {note}")
    print(f"speedup vs naive: {figures['speedup_vs_naive']}x; targets median <= 15 ms, "
          f"p99 <= 25 ms")
    print(f"memory: raw map {figures['raw_map_memory_mb']} MB (10 float64 layers), output "
          f"GridMap {figures['output_map_memory_mb']} MB")
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
