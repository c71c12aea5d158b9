"""SIGTERM stops every daemon within 2 s, in the middle of what it does, cleanly (exit 0).

Each daemon runs as systemd runs it (a child with its own notify socket) and
is stopped while busy: the simulator stepping in lockstep and rendering depth
frames for a subscriber, the gait daemon driving it, the Rerun bridge
recording, the planner in the middle of a plan or waiting for the robot's
acknowledgement. The figure is the time from the signal to the process' exit.
"""

import signal
import threading
import time

import numpy as np
import pytest

from protocol import FootstepPlan, GaitState, Goal, Heartbeat, Keys, Support
from protocol.mapfile import save_map
from protocol.scenario import load_scenario
from runtime.bus import Bus
from runtime.client import send_goal
from runtime.service import STOP_TIMEOUT_S, BusConfig, open_session

from .harness import (
    DaemonProcess,
    free_port,
    gait_args,
    planner_args,
    sim_args,
    viz_args,
    wait_until,
)

SCENARIO = "config/scenarios/obstacle-avoidance.toml"
STEP = "config/scenarios/simple-staircase-4cm.toml"


def assert_clean_exit(daemon: DaemonProcess, stop_s: float) -> None:
    log = daemon.log_text()
    assert stop_s < STOP_TIMEOUT_S, f"{daemon.name} took {stop_s:.2f} s to stop: {daemon.tail()}"
    assert daemon.proc.returncode == 0, daemon.tail()
    assert "FATAL" not in log and "Traceback" not in log, daemon.tail(20)
    assert "STOPPING=1" in [line for _t, line in daemon.messages]


def test_sim_gait_and_viz_stop_within_2_s_while_running(tmp_path):
    ports = {name: free_port() for name in ("sim", "gait", "viz")}

    def peers(name):
        return [p for n, p in ports.items() if n != name]

    sim = DaemonProcess("sim", sim_args(STEP, clock="lockstep", camera=True), ports["sim"],
                        tmp_path, peers("sim"))
    gait = DaemonProcess("gait", gait_args(), ports["gait"], tmp_path, peers("gait"))
    viz = DaemonProcess("viz", viz_args(str(tmp_path / "run.rrd")), ports["viz"], tmp_path,
                        peers("viz"))
    session = open_session(BusConfig(connect=tuple(f"tcp/127.0.0.1:{p}"
                                                   for p in ports.values())))
    try:
        frames = []
        session.declare_subscriber(Keys("nao").depth, lambda _s: frames.append(1))
        heartbeats: list[Heartbeat] = []
        Bus(session, Keys("nao"), "test").subscribe(Keys("nao").heartbeat("sim"), Heartbeat,
                                                    lambda _e, h: heartbeats.append(h))
        for daemon in (sim, gait, viz):
            daemon.wait_ready(120)
        # the gait drives the lockstep clock; frames are rendered for the subscriber
        wait_until(lambda: len(frames) >= 3 and heartbeats and
                   heartbeats[-1].counters.get("ticks", 0) > 50, 60, "the clock and frames")
        stop_times = {}
        for daemon in (sim, gait, viz):  # each stopped while the others run
            stop_times[daemon.name] = daemon.stop(signal.SIGTERM)
            assert_clean_exit(daemon, stop_times[daemon.name])
        print("stop times [s]:", {k: round(v, 3) for k, v in stop_times.items()})
    finally:
        session.close()
        for daemon in (sim, gait, viz):
            daemon.close()


@pytest.mark.parametrize("moment", ["planning", "awaiting the ack"])
def test_planner_stops_within_2_s_mid_goal(tmp_path, moment):
    scenario = load_scenario(SCENARIO)
    save_map(tmp_path / "map.npz", scenario.rasterise())
    port = free_port()
    # ack_timeout 30 s: without a bounded shutdown the wait for the ack outlasts the signal
    planner = DaemonProcess("planner", planner_args(str(tmp_path / "map.npz"),
                                                    ["--set", "ack_timeout_s=30.0"]),
                            port, tmp_path)
    session = open_session(BusConfig(connect=(f"tcp/127.0.0.1:{port}",)))
    stop = threading.Event()
    try:
        keys = Keys("nao")
        bus = Bus(session, keys, "test")
        plans: list[FootstepPlan] = []
        bus.subscribe(keys.plan, FootstepPlan, lambda _e, p: plans.append(p))  # never acked
        feet = bus.publisher(keys.gait_state, GaitState)
        x, y, yaw = scenario.start

        def stand_in_for_the_gait():
            while not stop.wait(0.02):
                feet.put(GaitState(tick=1, support=Support.DOUBLE, com=np.array([x, y, 0.22]),
                                   zmp=np.array([x, y, 0.0]),
                                   left_foot=np.array([x, y + 0.055, 0.0, yaw]),
                                   right_foot=np.array([x, y - 0.055, 0.0, yaw])))

        threading.Thread(target=stand_in_for_the_gait, daemon=True).start()
        planner.wait_ready(180)
        replies = []
        gx, gy = scenario.goal_position
        asker = threading.Thread(target=lambda: replies.append(send_goal(
            session, keys, Goal(goal_id="g", x=gx, y=gy, radius=0.1), 60.0)), daemon=True)
        time.sleep(0.3)  # the planner has the feet
        asker.start()
        if moment == "planning":
            time.sleep(0.3)  # a plan of this scenario takes ~1 s on these cores
        else:
            wait_until(lambda: plans, 60, "the plan (then the planner waits for its ack)")
        stop_s = planner.stop(signal.SIGTERM)
        assert_clean_exit(planner, stop_s)
        print(f"planner stopped {moment} in {stop_s:.3f} s")
        if moment == "awaiting the ack":
            asker.join(5.0)
            assert replies and replies[0] is not None and not replies[0].accepted, replies
    finally:
        stop.set()
        session.close()
        planner.close()
