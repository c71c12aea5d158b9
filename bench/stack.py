"""Benchmark: the whole stack over loopback Zenoh (sim, gait, planner, viz processes).

Runs one scenario as ``stairs sim run`` does (lockstep clock, map from the
simulated depth camera), with a CPU hog process competing for the two cores
during the walk, and measures from a client process on the bus:

- ``goal_to_liftoff_ms``: wall time from sending the goal to the first
  GaitState in single support (planning on the map from depth, the robot's
  ack, and the gait's start-up phase, in lockstep);
- ``depth_latency_p99_ms``: send-to-receive latency of 640x480 DepthFrames
  (from the sender's encode to the decoded frame in another process, as the
  planner receives them), with its median, p95, p99 while standing and while
  walking (the hog running), the fraction that came through shared memory,
  and ``robot_state_latency_p99_ms`` of the small RobotState beside it (the
  same tail for both says it is the host's scheduling, not the frame's size);
- ``lockstep_realtime_factor``: simulated seconds per wall second while the
  robot walks (the whole loop: physics, depth rendering, RobotState, gait
  tick, JointCommand);
- ``gait_tick_p99_under_load_ms``: the gait daemon's own tick time p99
  (its heartbeat), with the hog running and the planner fusing depth.

Usage: python bench/stack.py [--quick] [--scenario FILE]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

if sys.path and Path(sys.path[0]).resolve() == Path(__file__).resolve().parent:
    sys.path.pop(0)  # bench/protocol.py must not shadow the protocol package

import numpy as np

from protocol import (
    DepthFrame,
    Envelope,
    ExecutionStatus,
    GaitState,
    Goal,
    Heartbeat,
    Keys,
    RobotState,
    Support,
)
from protocol.codec import decode_envelope
from protocol.scenario import load_scenario
from runtime.bus import Bus
from runtime.client import TERMINAL_STATES, send_goal
from runtime.launch import Stack
from runtime.service import BusConfig, open_session
from runtime.stack import RunOptions, daemon_specs


def _hog(stop_at: float) -> None:
    """Burn one core until ``stop_at`` (time.time()), bounded."""
    x = 0
    while time.time() < stop_at:
        x = (x * 1103515245 + 12345) % 2147483647


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="walk for at most 4 s sim time")
    parser.add_argument("--scenario", default="config/scenarios/stair-climbing-unknown.toml")
    args = parser.parse_args()
    scenario = load_scenario(args.scenario)
    out = Path(tempfile.mkdtemp(prefix="stairs-bench-stack-"))
    specs = daemon_specs(scenario, RunOptions(scenario=args.scenario, out=str(out)), out)
    stack = Stack(specs, out / "logs")
    depth_latency_ms: list[float] = []
    depth_shared: list[bool] = []  # came as a shared-memory buffer
    depth_walking: list[bool] = []  # arrived while the hog ran
    state_latency_ms: list[float] = []
    ticks: list[tuple[float, int]] = []
    heartbeats: dict[str, Heartbeat] = {}
    liftoff: list[float] = []
    hog = None
    stack.start()
    session = open_session(BusConfig(connect=tuple(s.endpoint for s in specs)))
    try:
        keys = Keys("nao")
        bus = Bus(session, keys, "bench")

        def on_depth(sample: Any) -> None:  # decoded as Bus.subscribe does, plus how it came
            shared = sample.payload.as_shm() is not None
            envelope, frame = decode_envelope(sample.payload.to_bytes())
            if isinstance(frame, DepthFrame):
                depth_latency_ms.append((time.time_ns() - envelope.stamp_ns) / 1e6)
                depth_shared.append(shared)
                depth_walking.append(hog is not None)

        def on_state(envelope: Envelope, state: RobotState) -> None:
            ticks.append((time.monotonic(), state.tick))
            state_latency_ms.append((time.time_ns() - envelope.stamp_ns) / 1e6)

        def on_gait(_envelope: Envelope, gait: GaitState) -> None:
            if gait.support != Support.DOUBLE and not liftoff:
                liftoff.append(time.monotonic())

        depth_subscriber = session.declare_subscriber(keys.depth, on_depth)
        bus.subscribe(keys.robot_state, RobotState, on_state)
        bus.subscribe(keys.gait_state, GaitState, on_gait)
        bus.subscribe(keys.heartbeats, Heartbeat,
                      lambda _e, hb: heartbeats.__setitem__(hb.sender, hb))
        status = bus.latest(keys.execution_status, ExecutionStatus)
        while not ticks or ticks[-1][1] < 100:  # 1 s standing: the map fills
            stack.check_alive()
            time.sleep(0.05)
        gx, gy = scenario.goal_position
        sent = time.monotonic()
        reply = send_goal(session, keys, Goal(goal_id="bench", x=gx, y=gy,
                                              radius=scenario.goal_radius), 120.0)
        if reply is None or not reply.accepted:
            print(f"no plan: {reply.reason if reply else 'no answer'}", file=sys.stderr)
            return 1
        walk_limit = 4.0 if args.quick else 60.0  # [s] sim time
        hog = multiprocessing.Process(target=_hog, args=(time.time() + 600.0,), daemon=True)
        hog.start()
        walk_start = (time.monotonic(), ticks[-1][1])
        while True:
            stack.check_alive()
            last = status.get()
            if last is not None and last.plan_id == reply.plan_id and (
                    last.state in TERMINAL_STATES):
                break
            if (ticks[-1][1] - walk_start[1]) * 0.01 > walk_limit:
                break
            time.sleep(0.05)
        walk_end = ticks[-1]
        time.sleep(1.2)  # one more heartbeat with the loaded tick figures
        depth_subscriber.undeclare()
    finally:
        if hog is not None:
            hog.terminate()
        session.close()
        stack.stop()
    sim_s = (walk_end[1] - walk_start[1]) * 0.01
    wall_s = walk_end[0] - walk_start[0]
    gait = heartbeats.get("gait")
    tick_p99_ms = gait.counters.get("tick_us_p99", 0) / 1000 if gait else float("nan")
    overruns = gait.counters.get("overruns", 0) if gait else -1
    lat = np.asarray(depth_latency_ms)
    walking = np.asarray(depth_walking, dtype=bool)

    def p99(values: np.ndarray) -> float | None:
        return round(float(np.percentile(values, 99)), 2) if values.size else None
    figures = {
        "goal_to_liftoff_ms": round((liftoff[0] - sent) * 1e3, 1) if liftoff else None,
        "planning_time_ms": round(reply.planning_time_ms, 1),
        "depth_latency_median_ms": round(float(np.median(lat)), 2) if lat.size else None,
        "depth_latency_p95_ms": round(float(np.percentile(lat, 95)), 2) if lat.size else None,
        "depth_latency_p99_ms": p99(lat),
        "depth_latency_p99_standing_ms": p99(lat[~walking]),
        "depth_latency_p99_walking_ms": p99(lat[walking]),
        "depth_frames": int(lat.size),
        "depth_shared_memory_fraction": round(float(np.mean(depth_shared)), 3) if lat.size
        else None,
        "robot_state_latency_p99_ms": p99(np.asarray(state_latency_ms)),
        "lockstep_realtime_factor": round(sim_s / wall_s, 3) if wall_s > 0 else None,
        "gait_tick_p99_under_load_ms": round(tick_p99_ms, 3),
        "gait_overruns": overruns,
        "walk_sim_s": round(sim_s, 2),
    }
    print(f"stack benchmark on {scenario.name} (lockstep, CPU hog during the walk)")
    print(f"{'figure':34s} value")
    for key, value in figures.items():
        print(f"{key:34s} {value}")
    print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
