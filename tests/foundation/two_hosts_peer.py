"""One side of the two-host test, run inside a network namespace by ``test_two_hosts.py``.

Usage: ``python two_hosts_peer.py pc|robot``. The side opens its Zenoh session
from the shipped ``config/zenoh/<side>.json5``, declares a liveliness token,
watches every liveliness token of the robot, and then talks protocol:

- pc (the planner's host): answers ``Goal`` queries with a ``GoalReply`` and
  publishes its ``Heartbeat`` at 10 Hz;
- robot (the gait's host): publishes ``RobotState`` at 100 Hz and sends a
  ``Goal`` query until a reply arrives.

What it sees goes to stdout, one JSON object per line: ``ready``, ``alive`` /
``gone`` (liveliness PUT / DELETE, with ``key``), and the first message of each
kind it received as raw wire bytes (``hex``) so the test decodes them itself.
It runs until killed.
"""

from __future__ import annotations

import json
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

from protocol import Goal, GoalReply, Heartbeat, Keys, RobotState, decode, encode
from robot_sim.model import JOINT_NAMES
from runtime.service import BusConfig, open_session

ROOT = Path(__file__).resolve().parents[2]
KEYS = Keys("nao")
SENDERS = {"pc": "planner", "robot": "gait"}  # the daemon each host runs
GOAL = Goal(goal_id="g-two-hosts", x=1.25, y=-0.5, yaw=0.5, radius=0.1)
QUERY_PERIOD_S = 0.25  # [s] between Goal queries while no planner answers
GIVE_UP_S = 15.0  # [s] the robot stops querying after this long without a reply

_print_lock = threading.Lock()


def emit(event: str, **fields: Any) -> None:
    """Write one event line to stdout (the test reads them)."""
    with _print_lock:
        sys.stdout.write(json.dumps({"event": event, **fields}) + "\n")
        sys.stdout.flush()


def robot_state(tick: int) -> RobotState:
    """The RobotState the robot sends at ``tick`` (deterministic, so the test can rebuild it)."""
    n = len(JOINT_NAMES)
    phase = 0.01 * tick
    return RobotState(
        tick=tick,
        joint_names=list(JOINT_NAMES),
        joint_positions=0.1 * np.sin(phase + np.arange(n)),
        joint_velocities=0.2 * np.cos(phase + np.arange(n)),
        base_position=np.array([0.01 * tick, 0.0, 0.31]),
        base_orientation=np.array([0.0, 0.0, 0.0, 1.0]),
        imu_orientation=np.array([0.0, 0.0, 0.0, 1.0]),
        imu_angular_velocity=np.array([0.0, 0.01, 0.0]),
        imu_linear_acceleration=np.array([0.0, 0.0, 9.81]),
        left_fsr=np.array([5.0, 5.0, 5.0, 5.0]),
        right_fsr=np.array([6.0, 6.0, 6.0, 6.0]),
        left_contact=True,
        right_contact=True,
    )


class FirstOf:
    """Emit the first sample of a key as hex, and count the rest."""

    def __init__(self, event: str) -> None:
        self.event = event
        self.count = 0

    def __call__(self, sample: Any) -> None:
        """Subscriber callback."""
        self.count += 1
        if self.count == 1:
            emit(self.event, key=str(sample.key_expr), hex=sample.payload.to_bytes().hex())


def run_pc(session: Any, stop: threading.Event) -> None:
    """The planner's host: answer Goal queries, publish heartbeats."""

    def on_query(query: Any) -> None:
        payload = query.payload.to_bytes() if query.payload is not None else b""
        emit("goal", hex=payload.hex())
        goal = decode(payload)
        assert isinstance(goal, Goal)
        reply = GoalReply(goal_id=goal.goal_id, accepted=True, plan_id=f"plan-{goal.goal_id}",
                          steps=7, tree_size=120, iterations=300, planning_time_ms=12.5)
        query.reply(query.key_expr, encode(reply, sender=SENDERS["pc"]))

    states = FirstOf("robot_state")
    queryable = session.declare_queryable(KEYS.goal, on_query)
    subscriber = session.declare_subscriber(KEYS.robot_state, states)
    publisher = session.declare_publisher(KEYS.heartbeat(SENDERS["pc"]))
    start = time.monotonic()
    while not stop.wait(0.1):
        beat = Heartbeat(sender=SENDERS["pc"], state="ready", uptime_s=time.monotonic() - start,
                         counters={"robot_states": states.count})
        publisher.put(encode(beat, sender=SENDERS["pc"]))
    subscriber.undeclare()
    queryable.undeclare()


def run_robot(session: Any, stop: threading.Event) -> None:
    """The gait's host: publish robot states, query a goal until answered."""
    subscriber = session.declare_subscriber(KEYS.heartbeats, FirstOf("heartbeat"))
    publisher = session.declare_publisher(KEYS.robot_state)
    tick = 0
    answered = False
    start = next_query = time.monotonic()
    while not stop.wait(0.01):
        tick += 1
        publisher.put(encode(robot_state(tick), sender=SENDERS["robot"]))
        now = time.monotonic()
        if answered or now < next_query or now - start > GIVE_UP_S:
            continue
        next_query = now + QUERY_PERIOD_S
        # A short timeout: the loop keeps publishing while the query is out.
        for reply in session.get(KEYS.goal, payload=encode(GOAL, sender=SENDERS["robot"]),
                                 timeout=0.5):
            if reply.ok is not None:
                emit("goal_reply", hex=reply.ok.payload.to_bytes().hex())
                answered = True
    subscriber.undeclare()


def main(side: str) -> int:
    """Run one side until SIGTERM (or SIGKILL)."""
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    session = open_session(BusConfig(zenoh_config=str(ROOT / "config" / "zenoh" / f"{side}.json5")))

    def on_liveliness(sample: Any) -> None:
        alive = sample.kind == zenoh.SampleKind.PUT
        emit("alive" if alive else "gone", key=str(sample.key_expr))

    watcher = session.liveliness().declare_subscriber(KEYS.liveliness_all, on_liveliness,
                                                      history=True)
    token = session.liveliness().declare_token(KEYS.liveliness(SENDERS[side]))
    emit("ready", side=side)
    try:
        (run_pc if side == "pc" else run_robot)(session, stop)
    finally:
        token.undeclare()
        watcher.undeclare()
        session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
