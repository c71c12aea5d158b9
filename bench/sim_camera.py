"""Simulated Xtion frame rate: render + noise at VGA and QVGA, EGL and tiny renderer.

Scene: NAO standing at the start of stair-climbing-unknown, camera pose from its
kinematics. ``vga_fps`` / ``qvga_fps`` are for the renderer the camera picks by
default (EGL at VGA, tiny at QVGA: the faster one with software GL here); the
other renderer's figures are reported beside them from the same run. Prints a
table, then (last line) one JSON object.
"""

from __future__ import annotations

import argparse
import json
import logging
import statistics
import sys
import time
from pathlib import Path

# bench/protocol.py would shadow the protocol package when run as `python bench/x.py`
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import pybullet as pb  # noqa: E402

from protocol.scenario import load_scenario  # noqa: E402
from robot_sim import camera as cam  # noqa: E402
from robot_sim.estimator import LegOdometry  # noqa: E402
from robot_sim.nao import NaoSim  # noqa: E402

SCENARIO = Path(__file__).resolve().parents[1] / "config" / "scenarios" / "stair-climbing-unknown.toml"


def measure(sim: NaoSim, pose: cam.CameraPose, resolution: str, frames: int
            ) -> tuple[float, float, str]:
    """Median frame time and render time [s] in the sim's client, and the renderer's name."""
    camera = cam.XtionCamera(resolution=resolution, seed=0)
    camera.capture(sim.client, pose)  # warm-up
    name = "egl" if cam.renderer_for(sim.client) == pb.ER_BULLET_HARDWARE_OPENGL else "tiny"
    total, render = [], []
    for _ in range(frames):
        t0 = time.perf_counter()
        true = camera.render_true_depth(sim.client, pose)
        t1 = time.perf_counter()
        camera.measure(true)
        t2 = time.perf_counter()
        render.append(t1 - t0)
        total.append(t2 - t0)
    return statistics.median(total), statistics.median(render), name


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="few frames")
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)
    frames = 5 if args.quick else 30
    scenario = load_scenario(SCENARIO)
    results: dict[tuple[str, str], tuple[float, float]] = {}
    for egl in (True, False):
        with NaoSim(scenario, rendering=egl) as sim:
            state = sim.read_state()
            pose = LegOdometry.at_start(scenario).update(state.q, state.imu_quaternion,
                                                         state.foot_force)
            for resolution in ("vga", "qvga"):
                total, render, name = measure(sim, pose, resolution, frames)
                results[(name, resolution)] = (total, render)
    print(f"{'renderer':>8} {'res':>5} {'frame ms':>9} {'render ms':>10} {'fps':>7}  default")
    figures: dict[str, float] = {}
    for (name, resolution), (total, render) in sorted(results.items()):
        default = cam.XtionCamera(resolution=resolution).egl_wanted == (name == "egl")
        print(f"{name:>8} {resolution:>5} {total * 1e3:9.1f} {render * 1e3:10.1f} "
              f"{1.0 / total:7.1f}  {'*' if default else ''}")
        prefix = resolution if default else f"{resolution}_{name}"
        figures[f"{prefix}_fps"] = round(1.0 / total, 2)
        figures[f"{prefix}_frame_median_ms"] = round(total * 1e3, 2)
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
