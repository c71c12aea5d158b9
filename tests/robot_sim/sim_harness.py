"""The sim daemon in a thread plus a client session connected to it: what the sim tests share."""

from __future__ import annotations

import json
import queue
import threading
import time
from pathlib import Path

import numpy as np
import zenoh

from protocol import DepthFrame, Heartbeat, JointCommand, Keys, RobotState
from robot_sim import model
from robot_sim.daemon import SimDaemon, SimDaemonConfig
from runtime.bus import Bus
from runtime.config import load_config
from runtime.launch import free_tcp_port

SCENARIOS = Path(__file__).resolve().parents[2] / "config" / "scenarios"
TIMEOUT = 30.0  # [s] generous: the machine is shared


class Harness:
    """A sim daemon in a thread plus a client session connected to it.

    ``scenario``: a file name in config/scenarios, or a path.
    """

    def __init__(self, scenario: str | Path, *overrides: str) -> None:
        port = free_tcp_port()
        sets = [f"scenario={json.dumps(str(SCENARIOS / scenario))}",
                f'bus.listen=["tcp/127.0.0.1:{port}"]', "bus.zenoh_config=\"\"", *overrides]
        self.daemon = SimDaemon(load_config(SimDaemonConfig, None, sets))
        self.thread = threading.Thread(target=self.daemon.run, daemon=True)
        self.thread.start()
        conf = zenoh.Config()
        conf.insert_json5("mode", '"peer"')
        conf.insert_json5("scouting/multicast/enabled", "false")
        conf.insert_json5("connect/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
        self.session = zenoh.open(conf)
        self.keys = Keys("nao")
        self.bus = Bus(self.session, self.keys, "test")
        self.states: queue.Queue[RobotState] = queue.Queue()
        self.frames: queue.Queue[DepthFrame] = queue.Queue()
        self.bus.subscribe(self.keys.robot_state, RobotState, lambda _e, m: self.states.put(m))
        self.bus.subscribe(self.keys.depth, DepthFrame, lambda _e, m: self.frames.put(m))
        self.heartbeats: queue.Queue[Heartbeat] = queue.Queue()
        self.bus.subscribe(self.keys.heartbeat("sim"), Heartbeat,
                           lambda _e, m: self.heartbeats.put(m))
        self.commands = self.bus.publisher(self.keys.joint_command, JointCommand, express=True)
        self.sent = 0

    def next_state(self, predicate=lambda s: True) -> RobotState:
        deadline = time.monotonic() + TIMEOUT
        while time.monotonic() < deadline:
            try:
                state = self.states.get(timeout=0.5)
            except queue.Empty:
                continue
            if predicate(state):
                return state
        raise AssertionError("no matching RobotState")

    def command(self, q: np.ndarray) -> RobotState:
        """Send one JointCommand; return the state of the step it caused (lockstep)."""
        self.sent += 1
        target_tick = self.daemon.tick + 1
        self.commands.put(JointCommand(tick=self.sent, joint_names=list(model.JOINT_NAMES),
                                       positions=np.asarray(q, dtype=np.float64)))
        return self.next_state(lambda s: s.tick >= target_tick or s.fallen)

    def newest_frame(self) -> DepthFrame:
        """The newest depth frame heard (waits for one)."""
        frame = self.frames.get(timeout=TIMEOUT)
        while not self.frames.empty():
            frame = self.frames.get_nowait()
        return frame

    def close(self) -> None:
        self.bus.close()
        self.session.close()
        self.daemon.request_stop("test done")
        self.thread.join(10.0)
