"""The operator's client inside the robot's network namespace, for the link-cut trials.

Run as ``ip netns exec NS python link_cut_client.py ENDPOINT...`` (an endpoint
``listen:tcp/...`` is listened on instead of dialled: the planner on the PC dials it,
as the PC dials every robot-side peer). It reads one
JSON command a line on stdin (``{"cmd": "goal", "x": .., "y": ..}``, ``{"cmd":
"quit"}``) and writes one JSON event a line on stdout: ``ready``, ``reply``
(the GoalReply), ``status`` (each ExecutionStatus that differs from the last),
``support`` (each change of the gait's support phase) and ``fallen``. It only
watches and asks: it never commands the robot.
"""

from __future__ import annotations

import json
import sys
import threading
from typing import Any

from protocol import ExecutionStatus, GaitState, Goal, Keys, RobotState
from runtime.bus import Bus
from runtime.client import send_goal
from runtime.service import BusConfig, open_session

_out = threading.Lock()


def emit(event: str, **fields: Any) -> None:
    """One JSON line on stdout."""
    with _out:
        sys.stdout.write(json.dumps({"event": event, **fields}) + "\n")
        sys.stdout.flush()


def main(endpoints: list[str]) -> int:
    """Watch and ask until ``quit`` or the end of stdin."""
    listen = tuple(e.removeprefix("listen:") for e in endpoints if e.startswith("listen:"))
    connect = tuple(e for e in endpoints if not e.startswith("listen:"))
    session = open_session(BusConfig(connect=connect, listen=listen, shared_memory=False))
    keys = Keys("nao")
    bus = Bus(session, keys, "operator")
    last: dict[str, Any] = {"status": None, "support": None, "fallen": False}

    def on_status(_e: Any, status: ExecutionStatus) -> None:
        key = (status.plan_id, status.state.value, status.step_index, status.detail)
        if key != last["status"]:
            last["status"] = key
            emit("status", plan_id=status.plan_id, state=status.state.value,
                 step_index=status.step_index, detail=status.detail)

    def on_gait(_e: Any, state: GaitState) -> None:
        if state.support.value != last["support"]:
            last["support"] = state.support.value
            emit("support", support=state.support.value, step_index=state.step_index)

    def on_robot(_e: Any, state: RobotState) -> None:
        if state.fallen and not last["fallen"]:
            last["fallen"] = True
            emit("fallen")

    bus.subscribe(keys.execution_status, ExecutionStatus, on_status)
    bus.subscribe(keys.gait_state, GaitState, on_gait)
    bus.subscribe(keys.robot_state, RobotState, on_robot)
    emit("ready")
    try:
        for line in sys.stdin:
            command = json.loads(line)
            if command["cmd"] == "quit":
                break
            if command["cmd"] == "goal":
                reply = send_goal(session, keys, Goal(x=float(command["x"]),
                                                      y=float(command["y"]), radius=0.1),
                                  float(command.get("timeout", 30.0)))
                emit("reply", accepted=bool(reply and reply.accepted),
                     plan_id=reply.plan_id if reply else "", steps=reply.steps if reply else 0,
                     reason=reply.reason if reply else "no answer")
    finally:
        session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
