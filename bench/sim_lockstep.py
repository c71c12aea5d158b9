"""Benchmark: the simulator daemon alone in lockstep, driven by a bare controller, camera on.

``bench/stack.py`` measures the whole stack, where the gait, the planner and the
viewer bridge share the two cores with the simulator; this one measures what
the simulator itself costs a lockstep control period. It starts ``stairs sim
serve --clock lockstep`` on stair-climbing-unknown (VGA depth at 30 Hz of robot
time, as the stack runs it) and answers each RobotState at once with a
JointCommand holding the standing posture (the bare controller: no MPC, no IK),
from another process, over loopback Zenoh; a subscriber there receives every
depth frame and decodes it, as the planner does.

Figures (the robot standing; ``--quick``: 3 s of robot time, else 20 s):

- ``sim_lockstep_realtime_factor``: robot seconds per wall second of the
  simulator and the bare controller (its upper bound for the stack);
- ``sim_<section>_ms``, ``sim_cpu_<section>_ms``: the simulator's main loop
  per control period, wall and CPU (heartbeat ``time_us.*``, ``cpu_us.*``);
- ``cpu_sim_ms``, ``cpu_render_ms``: CPU of the simulator process and its render
  worker per control period;
- ``depth_latency_median_ms``, ``depth_latency_p99_ms``: from the simulator's
  encode to the decoded frame in the subscriber's process, and
  ``depth_shared_memory_fraction``, the share that came as shared memory.

Usage: python bench/sim_lockstep.py [--quick] [--set KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
from support.process_cpu import cpu_snapshot, per_period_ms  # bench/ is first on sys.path

from protocol import DepthFrame, Envelope, Heartbeat, JointCommand, Keys, RobotState
from protocol.codec import decode_envelope
from robot_sim import model
from runtime.bus import Bus
from runtime.launch import DaemonSpec, LaunchError, Stack
from runtime.service import BusConfig, open_session

SCENARIO = Path(__file__).resolve().parents[1] / "config" / "scenarios" / "stair-climbing-unknown.toml"
CONTROL_PERIOD_S = 0.01  # [s] one RobotState tick
WARM_UP_TICKS = 100  # [ticks] before the measured window: the pools and caches settle
START_TIMEOUT_S = 120.0  # [s] the daemon's set-up (numba kernels load from their cache)


class BareController:
    """Answers each new RobotState tick with one JointCommand of the standing posture."""

    def __init__(self, bus: Bus) -> None:
        """Subscribe to the robot state; commands go out from the subscriber's thread."""
        self._publisher = bus.publisher(bus.keys.joint_command, JointCommand)
        self._lock = threading.Lock()
        self._last_tick = -1
        self.ticks: list[tuple[float, int]] = []  # (monotonic arrival, tick)
        bus.subscribe(bus.keys.robot_state, RobotState, self._on_state)

    def _on_state(self, _envelope: Envelope, state: RobotState) -> None:
        with self._lock:
            if state.tick <= self._last_tick:  # a re-sent state: its command is on its way
                return
            self._last_tick = state.tick
            self.ticks.append((time.monotonic(), state.tick))
        self._publisher.put(JointCommand(tick=state.tick, joint_names=list(model.JOINT_NAMES),
                                         positions=model.STAND_POSTURE))


def main() -> int:
    """Run the simulator against the bare controller; print the table and the JSON line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="3 s of robot time (else 20 s)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="a simulator setting, as `stairs sim serve --set` takes it")
    args = parser.parse_args()
    seconds = 3.0 if args.quick else 20.0  # [s] robot time measured
    out = Path(tempfile.mkdtemp(prefix="stairs-bench-sim-lockstep-"))
    sets = [a for kv in args.set for a in ("--set", kv)]
    spec = DaemonSpec("sim", ["sim", "serve", "--scenario", str(SCENARIO), "--clock", "lockstep",
                              *sets])
    stack = Stack([spec], out / "logs")
    latency_ms: list[float] = []
    shared: list[bool] = []
    beats: list[tuple[float, Heartbeat]] = []
    try:
        stack.start(START_TIMEOUT_S)
    except LaunchError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2 if "exited" in str(exc) else 1
    session = open_session(BusConfig(connect=(spec.endpoint,)))
    try:
        bus = Bus(session, Keys("nao"), "bench")

        def on_depth(sample: Any) -> None:  # decoded as the planner's Bus.subscribe does
            in_shm = sample.payload.as_shm() is not None
            envelope, frame = decode_envelope(sample.payload.to_bytes())
            if isinstance(frame, DepthFrame):
                latency_ms.append((time.time_ns() - envelope.stamp_ns) / 1e6)
                shared.append(in_shm)

        depth = session.declare_subscriber(bus.keys.depth, on_depth)
        bus.subscribe(bus.keys.heartbeat("sim"), Heartbeat,
                      lambda _e, beat: beats.append((time.monotonic(), beat)))
        controller = BareController(bus)
        deadline = time.monotonic() + 60.0 + 60.0 * seconds  # bounded even at 1/60 real time
        while (not controller.ticks or controller.ticks[-1][1] < WARM_UP_TICKS) and (
                time.monotonic() < deadline):
            stack.check_alive()
            time.sleep(0.02)
        begin, frames_before = controller.ticks[-1], len(latency_ms)
        cpu_begin = cpu_snapshot([("sim", stack.children["sim"].proc.pid)])
        while controller.ticks[-1][1] - begin[1] < seconds / CONTROL_PERIOD_S and (
                time.monotonic() < deadline):
            stack.check_alive()
            time.sleep(0.02)
        end = controller.ticks[-1]
        cpu_end = cpu_snapshot([("sim", stack.children["sim"].proc.pid)])
        time.sleep(1.2)  # one more heartbeat after the window
        depth.undeclare()
    finally:
        session.close()
        stack.stop()
    periods = end[1] - begin[1]
    lat = np.asarray(latency_ms[frames_before:])
    figures: dict[str, Any] = {
        "sim_lockstep_realtime_factor": round(periods * CONTROL_PERIOD_S / (end[0] - begin[0]),
                                              3),
        "periods": periods,
        "depth_frames": int(lat.size),
        "depth_latency_median_ms": round(float(np.median(lat)), 2) if lat.size else None,
        "depth_latency_p99_ms": round(float(np.percentile(lat, 99)), 2) if lat.size else None,
        "depth_shared_memory_fraction": round(float(np.mean(shared[frames_before:])), 3)
        if lat.size else None,
    }
    for name in sorted(cpu_end):
        figures[f"cpu_{name}_ms"] = round((cpu_end[name] - cpu_begin.get(name, 0.0))
                                          / max(1, periods) * 1e3, 3)  # per control period
    for section, ms in per_period_ms(beats, begin[0], end[0] + 1.2).items():
        figures[f"sim_{section}_ms"] = round(ms, 3)
    figures["load_average"] = round(os.getloadavg()[0], 2)  # others' work shares the cores
    figures["niceness"] = os.nice(0)
    print("simulator alone in lockstep (VGA depth at 30 Hz), bare controller, robot standing")
    print(f"{'figure':32s} value")
    for key, value in figures.items():
        print(f"{key:32s} {value}")
    print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
