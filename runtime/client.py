"""Client of a running stack: ``stairs goal``, ``stairs status``, ``stairs cancel``.

``stairs goal X Y`` sends a Goal to the planner (a Zenoh query, answered by a
GoalReply once a plan is found or not), then follows the gait daemon's
ExecutionStatus to the end, printing progress. Exit codes: 0 goal reached,
3 no plan, 4 execution failed/stopped/fallen, 5 no answer (stack not running),
2 bad input.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
import threading
import time
import uuid
from collections.abc import Iterator
from typing import Any

from protocol import (
    Cancel,
    Envelope,
    ExecutionState,
    ExecutionStatus,
    Goal,
    GoalReply,
    Heartbeat,
    InputError,
    Keys,
    ProtocolError,
    decode,
    encode,
)
from runtime.bus import Bus
from runtime.service import BusConfig, open_session

DEFAULT_ENDPOINTS = ("tcp/127.0.0.1:7447", "tcp/127.0.0.1:7448", "tcp/127.0.0.1:7449",
                     "tcp/127.0.0.1:7450")  # config/zenoh/local.json5
EXIT_NO_PLAN = 3
EXIT_EXECUTION_FAILED = 4
EXIT_NO_ANSWER = 5
TERMINAL_STATES = {ExecutionState.DONE, ExecutionState.FAILED, ExecutionState.STOPPED,
                   ExecutionState.FALLEN}


def add_arguments(parser: argparse.ArgumentParser, name: str) -> None:
    """Arguments of ``stairs goal``/``status``/``cancel``."""
    if name == "goal":
        parser.add_argument("x", type=float, help="goal x [m] in the world frame")
        parser.add_argument("y", type=float, help="goal y [m]")
        parser.add_argument("--yaw", type=float, default=None, help="desired heading [rad]")
        parser.add_argument("--radius", type=float, default=0.10, help="goal radius [m]")
        parser.add_argument("--timeout", type=float, default=120.0,
                            help="give up following after this many seconds [s]")
        parser.add_argument("--no-follow", action="store_true",
                            help="return once the plan is accepted")
    parser.add_argument("--robot", default="nao", help="robot name in the key expressions")
    parser.add_argument("--connect", action="append", default=None, metavar="ENDPOINT",
                        help="Zenoh endpoint(s) of the stack (default: the local ports)")
    parser.add_argument("--plan-timeout", type=float, default=60.0,
                        help="wait this long for the planner's answer [s]")


@contextlib.contextmanager
def _client(args: argparse.Namespace) -> Iterator[tuple[Any, Keys, Bus]]:
    """A session on the stack's endpoints, its keys and a bus; closed on exit."""
    endpoints = tuple(args.connect) if args.connect else DEFAULT_ENDPOINTS
    keys = Keys(robot=args.robot)
    session = open_session(BusConfig(robot=args.robot, connect=endpoints))
    try:
        yield session, keys, Bus(session, keys, "client")
    finally:
        session.close()


def send_goal(session: Any, keys: Keys, goal: Goal, timeout_s: float) -> GoalReply | None:
    """Query the planner with ``goal``; the reply, or None when nobody answered.

    A query that ends at once without any reply found no planner yet (a
    session just opened may not have heard of the planner's queryable): it is
    sent again until ``timeout_s``. A query that was delivered is never repeated.
    """
    deadline = time.monotonic() + timeout_s
    payload = encode(goal, sender="client")
    while True:
        sent = time.monotonic()
        replies = list(session.get(keys.goal, payload=payload,
                                   timeout=max(0.1, deadline - sent)))
        for reply in replies:
            if reply.ok is None:
                continue
            try:
                message = decode(reply.ok.payload.to_bytes())
            except ProtocolError as exc:
                print(f"stairs goal: ignoring a malformed reply: {exc}", file=sys.stderr)
                continue
            if isinstance(message, GoalReply):
                return message
        if replies or time.monotonic() - sent > 1.0 or time.monotonic() > deadline:
            return None
        time.sleep(0.2)


def _run_goal(args: argparse.Namespace) -> int:
    for name in ("x", "y", "radius"):
        if not math.isfinite(getattr(args, name)):
            raise InputError("must be finite", field=name)
    if args.radius <= 0:
        raise InputError(f"must be positive, got {args.radius}", field="radius")
    with _client(args) as (session, keys, bus):
        statuses: list[ExecutionStatus] = []
        changed = threading.Event()

        def on_status(_envelope: Envelope, status: ExecutionStatus) -> None:
            statuses.append(status)
            changed.set()

        bus.subscribe(keys.execution_status, ExecutionStatus, on_status)
        goal = Goal(goal_id=uuid.uuid4().hex[:12], x=args.x, y=args.y, yaw=args.yaw,
                    radius=args.radius)
        print(f"goal {goal.goal_id}: ({goal.x:.3f}, {goal.y:.3f}) radius {goal.radius:.2f} m")
        reply = send_goal(session, keys, goal, args.plan_timeout)
        if reply is None:
            print("stairs goal: no answer from a planner (is the stack running?)",
                  file=sys.stderr)
            return EXIT_NO_ANSWER
        if not reply.accepted:
            print(f"no plan: {reply.reason}")
            return EXIT_NO_PLAN
        print(f"plan {reply.plan_id}: {reply.steps} steps, tree {reply.tree_size}, "
              f"{reply.planning_time_ms:.0f} ms")
        if args.no_follow:
            return 0
        deadline = time.monotonic() + args.timeout
        shown: tuple[ExecutionState | None, int | None] = (None, None)
        while time.monotonic() < deadline:
            changed.wait(0.5)
            changed.clear()
            mine = [s for s in statuses if s.plan_id == reply.plan_id]
            if not mine:
                continue
            last = mine[-1]
            if (last.state, last.step_index) != shown:
                shown = (last.state, last.step_index)
                print(f"  {last.state}: step {max(last.step_index, 0)}/{last.steps_total}"
                      + (f" ({last.detail})" if last.detail else ""), flush=True)
            if last.state in TERMINAL_STATES:
                return 0 if last.state == ExecutionState.DONE else EXIT_EXECUTION_FAILED
        print(f"stairs goal: no end of execution within {args.timeout:.0f} s", file=sys.stderr)
        return EXIT_NO_ANSWER


def _run_status(args: argparse.Namespace) -> int:
    with _client(args) as (_session, keys, bus):
        heartbeats: dict[str, Heartbeat] = {}
        status = bus.latest(keys.execution_status, ExecutionStatus)
        bus.subscribe(keys.heartbeats, Heartbeat,
                      lambda _e, hb: heartbeats.__setitem__(hb.sender, hb))
        time.sleep(1.5)  # heartbeats come at 1 Hz
        if not heartbeats:
            print("no daemon answered (is the stack running?)")
            return EXIT_NO_ANSWER
        for name, hb in sorted(heartbeats.items()):
            print(f"{name:8s} {hb.state:10s} up {hb.uptime_s:7.1f} s")
        last = status.get()
        if last is not None:
            print(f"execution: {last.state} plan {last.plan_id} step {last.step_index}/"
                  f"{last.steps_total} {last.detail}".rstrip())
        return 0


def _run_cancel(args: argparse.Namespace) -> int:
    with _client(args) as (_session, keys, bus):
        publisher = bus.publisher(keys.cancel, Cancel)
        time.sleep(0.5)  # let the publisher meet its subscribers
        publisher.put(Cancel(reason="stairs cancel"))
        print("cancel sent")
        return 0


def run(args: argparse.Namespace) -> int:
    """Dispatch on the subcommand name."""
    return {"goal": _run_goal, "status": _run_status, "cancel": _run_cancel}[args.command](args)
