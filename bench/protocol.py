"""Protocol codec benchmark: encode + decode time of the bus' main messages.

    python bench/protocol.py [--quick]

Cases: a 640x480 uint16 depth frame (30 Hz on the bus), a 40-step footstep plan
with 21 swing samples per step, and the 100 Hz pair JointCommand / RobotState
(26 joints). Each iteration encodes and decodes (with full validation) once.
Prints a table, then as its last line one JSON object (units in key names):
DESIGN 4.4's ``depth_frame_codec_median_us``, ``plan_codec_median_us``, and more.

The file has the name DESIGN 4.4 gives it, which is also the package it
measures: a script run as ``python bench/NAME.py`` has ``bench/`` first on
``sys.path``, so its ``import protocol`` (this one's too) finds this file first.
Imported under that name, this module hands over to the package: it imports
the real one with ``bench/`` left out of the path for that one import and puts
it in ``sys.modules`` in its own place (the import statement returns what
``sys.modules`` holds). No bench script needs ``sys.path`` work of its own.
"""

from __future__ import annotations

import importlib
import os
import sys

if __name__ == "protocol":  # imported in place of the package: hand over to it
    _bench_dir = os.path.dirname(os.path.abspath(__file__))
    _saved_path = sys.path[:]
    sys.path[:] = [entry for entry in sys.path
                   if os.path.abspath(entry or os.curdir) != _bench_dir]
    try:
        del sys.modules[__name__]
        sys.modules[__name__] = importlib.import_module("protocol")
    finally:
        sys.path[:] = _saved_path

import argparse
import json
import time

import numpy as np

import protocol as p

NAO_JOINTS = 26


def depth_frame(rng: np.random.Generator) -> p.DepthFrame:
    depth = rng.integers(500, 3500, size=(480, 640), dtype=np.uint16)
    return p.DepthFrame(width=640, height=480, fx=570.3422, fy=570.3422, cx=314.5, cy=235.5,
                        depth=depth, camera_position=np.array([0.05, 0.0, 0.52]),
                        camera_orientation=np.array([-0.5, 0.5, -0.5, 0.5]),
                        capture_stamp_ns=time.time_ns())


def plan(rng: np.random.Generator, steps: int = 40, samples: int = 21) -> p.FootstepPlan:
    footsteps = []
    for i in range(steps):
        side = p.Side.LEFT if i % 2 else p.Side.RIGHT
        x, y = 0.05 * (i + 1), 0.055 if i % 2 else -0.055
        swing = np.column_stack([np.linspace(x - 0.1, x, samples), np.full(samples, y),
                                 0.04 * np.sin(np.linspace(0.0, np.pi, samples))])
        footsteps.append(p.Footstep(side=side, x=x, y=y, z=0.02 * (i // 10), yaw=0.0,
                                    swing_height=0.03, swing=swing))
    return p.FootstepPlan(plan_id="bench", start=p.Stance(
        left=p.FootPose(x=0.0, y=0.055, z=0.0, yaw=0.0),
        right=p.FootPose(x=0.0, y=-0.055, z=0.0, yaw=0.0)), footsteps=footsteps)


def joint_command(rng: np.random.Generator) -> p.JointCommand:
    return p.JointCommand(tick=1, joint_names=[f"Joint{i}" for i in range(NAO_JOINTS)],
                          positions=rng.uniform(-1, 1, NAO_JOINTS))


def robot_state(rng: np.random.Generator) -> p.RobotState:
    unit = np.array([0.0, 0.0, 0.0, 1.0])
    return p.RobotState(tick=1, joint_names=[f"Joint{i}" for i in range(NAO_JOINTS)],
                        joint_positions=rng.uniform(-1, 1, NAO_JOINTS),
                        joint_velocities=rng.uniform(-1, 1, NAO_JOINTS),
                        base_position=np.array([0.0, 0.0, 0.33]), base_orientation=unit,
                        imu_orientation=unit, imu_angular_velocity=np.zeros(3),
                        imu_linear_acceleration=np.array([0.0, 0.0, 9.81]),
                        left_fsr=np.full(4, 6.0), right_fsr=np.full(4, 6.0),
                        left_contact=True, right_contact=True)


def measure(message: p.Message, iterations: int) -> dict[str, float]:
    """Median/p99 of encode, decode and encode+decode [us], plus the size [bytes]."""
    data = p.encode(message)
    assert p.decode(data) == message
    enc, dec, both = [], [], []
    for _ in range(iterations):
        t0 = time.perf_counter_ns()
        data = p.encode(message)
        t1 = time.perf_counter_ns()
        p.decode(data)
        t2 = time.perf_counter_ns()
        enc.append(t1 - t0)
        dec.append(t2 - t1)
        both.append(t2 - t0)
    us = {name: np.asarray(v, dtype=np.float64) * 1e-3
          for name, v in (("encode", enc), ("decode", dec), ("codec", both))}
    out = {"bytes": float(len(data))}
    for name, values in us.items():
        out[f"{name}_median_us"] = float(np.median(values))
        out[f"{name}_p99_us"] = float(np.percentile(values, 99))
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short run (fewer iterations)")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    scale = 1 if args.quick else 10
    cases = {
        "depth_frame": (depth_frame(rng), 100 * scale),
        "plan": (plan(rng), 50 * scale),
        "joint_command": (joint_command(rng), 300 * scale),
        "robot_state": (robot_state(rng), 300 * scale),
    }
    results = {name: measure(message, n) for name, (message, n) in cases.items()}
    print(f"{'message':<15}{'bytes':>9}{'enc med':>10}{'dec med':>10}{'codec med':>11}"
          f"{'codec p99':>11}   [us]")
    for name, r in results.items():
        print(f"{name:<15}{r['bytes']:>9.0f}{r['encode_median_us']:>10.1f}"
              f"{r['decode_median_us']:>10.1f}{r['codec_median_us']:>11.1f}"
              f"{r['codec_p99_us']:>11.1f}")
    figures: dict[str, float] = {}
    for name, r in results.items():
        figures[f"{name}_codec_median_us"] = round(r["codec_median_us"], 2)
        figures[f"{name}_codec_p99_us"] = round(r["codec_p99_us"], 2)
        figures[f"{name}_encode_median_us"] = round(r["encode_median_us"], 2)
        figures[f"{name}_decode_median_us"] = round(r["decode_median_us"], 2)
        figures[f"{name}_bytes"] = r["bytes"]
    print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
