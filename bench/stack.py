"""Benchmark: the whole stack over loopback Zenoh (sim, gait, planner, viz processes).

Runs one scenario as ``stairs sim run`` does (lockstep clock, map from the
simulated depth camera at 30 Hz), lets the robot walk a while alone on the
machine, then with a CPU hog process competing for the two cores, and
measures from a client process on the bus:

- ``goal_to_liftoff_sim_ms``: robot time from the goal's arrival to the first
  foot leaving the ground (the first RobotState with a foot's FSRs under the
  contact threshold: planning on the map from depth, the robot's ack, and the
  gait's start-up phase), and ``goal_to_liftoff_ms``, the same in wall time;
- ``depth_latency_p99_ms``: send-to-receive latency of 640x480 DepthFrames
  (from the sender's encode to the decoded frame in another process, as the
  planner receives them) with all daemons running, the hog not yet started;
  its median and p95, its p99 while standing (before the goal), while walking
  and under load (``_under_load``: the hog running), the fraction that came
  through shared memory, and ``robot_state_latency_p99_ms`` of the small
  RobotState beside it (the same tail for both says it is the host's
  scheduling, not the frame's size);
- ``lockstep_realtime_factor``: simulated seconds per wall second while the
  robot walks, the hog not yet started (the whole loop: physics, depth
  rendering at 30 Hz, RobotState, gait tick, JointCommand), and
  ``lockstep_realtime_factor_under_load`` with the hog running; beside them
  the simulator's main loop per control period by section (its heartbeat's
  ``time_us.*`` and ``cpu_us.*``: ``sim_<section>_ms`` wall,
  ``sim_cpu_<section>_ms`` its CPU; ``wait`` is the bus round trip and the
  gait's tick), the CPU every process used per control period
  (``cpu_<process>_ms``) and ``realtime_factor_cpu_bound``, the factor those
  CPU figures allow on two free cores, the lower of
  ``realtime_factor_chain_bound`` (the sim-gait chain runs one after the
  other) and ``realtime_factor_cores_bound`` (all processes share the two
  cores); see docs/performance.md;
- ``gait_tick_p99_under_load_ms``: the gait daemon's own tick time p99
  (its heartbeat), with the hog running and the planner fusing depth.

Usage: python bench/stack.py [--quick] [--scenario FILE] [--set DAEMON.KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from support.process_cpu import cpu_snapshot, per_period_ms  # bench/ is first on sys.path

from protocol import (
    DepthFrame,
    Envelope,
    ExecutionStatus,
    Goal,
    Heartbeat,
    Keys,
    RobotState,
)
from protocol.codec import decode_envelope
from protocol.errors import ConfigError, ScenarioError
from protocol.scenario import load_scenario
from robot_sim.scenario_run import READY_TIMEOUT_S, RunOptions, daemon_specs
from runtime.bus import Bus
from runtime.client import TERMINAL_STATES, send_goal
from runtime.launch import Stack
from runtime.service import BusConfig, open_session

CORES = 2  # the machine the figures are for (realtime_factor_cores_bound)


def _hog(stop_at: float) -> None:
    """Burn one core until ``stop_at`` (time.time()), bounded."""
    x = 0
    while time.time() < stop_at:
        x = (x * 1103515245 + 12345) % 2147483647


def _cpu_snapshot(stack: Stack) -> dict[str, float]:
    """CPU seconds used so far by each daemon (and the simulator's render worker)."""
    return cpu_snapshot([(name, child.proc.pid) for name, child in stack.children.items()])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true",
                        help="walk 3 s (sim time) alone, then 2 s beside the hog")
    parser.add_argument("--scenario", default="config/scenarios/stair-climbing-unknown.toml")
    parser.add_argument("--set", action="append", default=[], metavar="DAEMON.KEY=VALUE",
                        help="a daemon setting, as `stairs sim run --set` takes it (repeatable)")
    args = parser.parse_args()
    try:
        scenario = load_scenario(args.scenario)
        out = Path(tempfile.mkdtemp(prefix="stairs-bench-stack-"))
        specs = daemon_specs(scenario, RunOptions(scenario=args.scenario, out=str(out),
                                                  extra=tuple(args.set)), out)
    except (ConfigError, ScenarioError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    stack = Stack(specs, out / "logs")
    depth_latency_ms: list[float] = []
    depth_shared: list[bool] = []  # came as a shared-memory buffer
    depth_phase: list[str] = []  # standing (before the goal), walking, loaded (the hog ran)
    state_latency_ms: list[float] = []
    state_phase: list[str] = []
    ticks: list[tuple[float, int]] = []
    heartbeats: dict[str, Heartbeat] = {}
    sim_beats: list[tuple[float, Heartbeat]] = []  # (monotonic arrival, heartbeat)
    goal_tick: list[int] = []  # the robot's tick when the goal went out
    liftoff: list[tuple[float, int]] = []  # (monotonic, tick): first foot off the ground
    hog = None
    stack.start(READY_TIMEOUT_S)  # as stairs sim run: the planner warms its kernels up
    session = open_session(BusConfig(connect=tuple(s.endpoint for s in specs)))
    try:
        keys = Keys("nao")
        bus = Bus(session, keys, "bench")

        def current_phase() -> str:
            return "loaded" if hog is not None else "walking" if goal_tick else "standing"

        def on_depth(sample: Any) -> None:  # decoded as Bus.subscribe does, plus how it came
            shared = sample.payload.as_shm() is not None
            envelope, frame = decode_envelope(sample.payload.to_bytes())
            if isinstance(frame, DepthFrame):
                depth_latency_ms.append((time.time_ns() - envelope.stamp_ns) / 1e6)
                depth_shared.append(shared)
                depth_phase.append(current_phase())

        def on_state(envelope: Envelope, state: RobotState) -> None:
            now = time.monotonic()
            ticks.append((now, state.tick))
            state_latency_ms.append((time.time_ns() - envelope.stamp_ns) / 1e6)
            state_phase.append(current_phase())
            if goal_tick and not liftoff and state.tick > goal_tick[0] and not (
                    state.left_contact and state.right_contact):
                liftoff.append((now, state.tick))

        def on_heartbeat(_envelope: Envelope, beat: Heartbeat) -> None:
            heartbeats[beat.sender] = beat
            if beat.sender == "sim":
                sim_beats.append((time.monotonic(), beat))

        depth_subscriber = session.declare_subscriber(keys.depth, on_depth)
        bus.subscribe(keys.robot_state, RobotState, on_state)
        bus.subscribe(keys.heartbeats, Heartbeat, on_heartbeat)
        status = bus.latest(keys.execution_status, ExecutionStatus)
        while not ticks or ticks[-1][1] < 100:  # 1 s standing: the map fills
            stack.check_alive()
            time.sleep(0.05)
        gx, gy = scenario.goal_position
        goal_tick.append(ticks[-1][1])
        sent = time.monotonic()
        reply = send_goal(session, keys, Goal(goal_id="bench", x=gx, y=gy,
                                              radius=scenario.goal_radius), 120.0)
        if reply is None or not reply.accepted:
            print(f"no plan: {reply.reason if reply else 'no answer'}", file=sys.stderr)
            return 1
        alone_s, loaded_s = (3.0, 2.0) if args.quick else (6.0, 54.0)  # [s] sim time
        phases: dict[str, tuple[tuple[float, int], tuple[float, int]]] = {}
        cpu: dict[str, dict[str, float]] = {}  # phase -> process -> CPU seconds in it
        load: dict[str, float] = {}  # phase -> the host's 1-minute load average at its end
        for phase, limit in (("alone", alone_s), ("loaded", loaded_s)):
            if phase == "loaded":
                hog = multiprocessing.Process(target=_hog, args=(time.time() + 600.0,),
                                              daemon=True)
                hog.start()
            begin = ticks[-1]
            cpu_begin = _cpu_snapshot(stack)
            while True:
                stack.check_alive()
                last = status.get()
                done = last is not None and last.plan_id == reply.plan_id and (
                    last.state in TERMINAL_STATES)
                if done or (ticks[-1][1] - begin[1]) * 0.01 >= limit:
                    break
                time.sleep(0.05)
            phases[phase] = (begin, ticks[-1])
            load[phase] = os.getloadavg()[0]
            cpu[phase] = {name: used - cpu_begin.get(name, 0.0)
                          for name, used in _cpu_snapshot(stack).items()}
            if done:
                break
        time.sleep(1.2)  # one more heartbeat with the loaded tick figures
        depth_subscriber.undeclare()
    finally:
        if hog is not None:
            hog.terminate()
        session.close()
        stack.stop()
    gait = heartbeats.get("gait")
    tick_p99_ms = gait.counters.get("tick_us_p99", 0) / 1000 if gait else float("nan")
    overruns = gait.counters.get("overruns", 0) if gait else -1
    lat_all = np.asarray(depth_latency_ms)
    phases_of_frames = np.asarray(depth_phase)
    lat = lat_all[phases_of_frames != "loaded"]  # all daemons running, nothing else of ours
    state_lat = np.asarray(state_latency_ms)

    def p99(values: np.ndarray) -> float | None:
        return round(float(np.percentile(values, 99)), 2) if values.size else None

    def realtime_factor(phase: str) -> float | None:
        if phase not in phases:
            return None
        (wall0, tick0), (wall1, tick1) = phases[phase]
        return round((tick1 - tick0) * 0.01 / (wall1 - wall0), 3) if wall1 > wall0 else None

    walk = (phases["alone"][0], phases.get("loaded", phases["alone"])[1])
    figures: dict[str, Any] = {
        "goal_to_liftoff_sim_ms": (liftoff[0][1] - goal_tick[0]) * 10 if liftoff else None,
        "goal_to_liftoff_ms": round((liftoff[0][0] - sent) * 1e3, 1) if liftoff else None,
        "planning_time_ms": round(reply.planning_time_ms, 1),
        "depth_latency_median_ms": round(float(np.median(lat)), 2) if lat.size else None,
        "depth_latency_p95_ms": round(float(np.percentile(lat, 95)), 2) if lat.size else None,
        "depth_latency_p99_ms": p99(lat),
        "depth_latency_p99_standing_ms": p99(lat_all[phases_of_frames == "standing"]),
        "depth_latency_p99_walking_ms": p99(lat_all[phases_of_frames == "walking"]),
        "depth_latency_p99_under_load_ms": p99(lat_all[phases_of_frames == "loaded"]),
        "depth_frames": int(lat_all.size),
        "depth_shared_memory_fraction": round(float(np.mean(depth_shared)), 3) if lat_all.size
        else None,
        "robot_state_latency_p99_ms": p99(state_lat[np.asarray(state_phase) != "loaded"]),
        "robot_state_latency_p99_under_load_ms": p99(
            state_lat[np.asarray(state_phase) == "loaded"]),
        "lockstep_realtime_factor": realtime_factor("alone"),
        "lockstep_realtime_factor_under_load": realtime_factor("loaded"),
        "gait_tick_p99_under_load_ms": round(tick_p99_ms, 3),
        "gait_overruns": overruns,
        "walk_sim_s": round((walk[1][1] - walk[0][1]) * 0.01, 2),
        "load_average": round(load.get("alone", 0.0), 2),  # others' work shares the 2 cores
    }
    (wall0, tick0), (wall1, tick1) = phases["alone"]
    for section, ms in per_period_ms(sim_beats, wall0, wall1).items():
        figures[f"sim_{section}_ms"] = round(ms, 3)  # per control period, walking alone
    per_period = {name: used / max(1, tick1 - tick0) * 1e3  # [ms] CPU per control period
                  for name, used in sorted(cpu.get("alone", {}).items())}
    for name, ms in per_period.items():
        figures[f"cpu_{name}_ms"] = round(ms, 3)
    if {"sim", "gait"} <= per_period.keys():
        # what these CPU figures allow on 2 free cores: the lockstep chain (sim, then gait)
        # runs one after the other, and all processes share 2 cores; the lower one binds
        chain = 10.0 / (per_period["sim"] + per_period["gait"])
        cores = 10.0 * CORES / sum(per_period.values())
        figures["realtime_factor_chain_bound"] = round(chain, 3)
        figures["realtime_factor_cores_bound"] = round(cores, 3)
        figures["realtime_factor_cpu_bound"] = round(min(chain, cores), 3)
    figures["niceness"] = os.nice(0)  # the stack's (inherited): others' work at 0 comes first
    print(f"stack benchmark on {scenario.name} (lockstep, camera 30 Hz; walking alone, "
          "then beside a CPU hog)")
    print(f"{'figure':38s} value")
    for key, value in figures.items():
        print(f"{key:38s} {value}")
    print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
