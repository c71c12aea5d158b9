"""Client of a running stack: ``stairs goal``, ``stairs status``, ``stairs cancel``.

``stairs goal X Y`` sends a Goal to the planner (a Zenoh query, answered by a
GoalReply once a plan is found or not), then follows the gait daemon's
ExecutionStatus to the end: a progress bar on a terminal, one line per change
otherwise (:class:`GoalProgress`). ``stairs status`` prints each daemon's
heartbeat with every counter it carries. Exit codes: 0 goal reached, 3 no
plan, 4 execution failed/stopped/fallen, 5 no answer (stack not running), 2
bad input.

On a secured bus the client is an identity like any daemon: ``--config FILE``
(a TOML file with a ``[bus]`` table, as the daemons' configs have:
``zenoh_config``, ``credentials``, ``connect``, ...; paths relative to the
file), or ``--zenoh-config`` and ``--credentials`` on the command line
(``$STAIRS_ZENOH_CREDENTIALS`` otherwise). With ``secure-local.json5`` and the
``operator`` identity the session is mutual TLS, so the daemons know who sends
the goal and take it only from a client the config lists; the client in turn
takes replies, status and heartbeats only from the daemons that own them.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import math
import os
import shutil
import sys
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any, TextIO

import numpy as np

from protocol import (
    Cancel,
    Envelope,
    ExecutionState,
    ExecutionStatus,
    FootstepPlan,
    GaitState,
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
from runtime.config import load_config, param
from runtime.service import BusConfig, open_session

DEFAULT_ENDPOINTS = ("tcp/127.0.0.1:7447", "tcp/127.0.0.1:7448", "tcp/127.0.0.1:7449",
                     "tcp/127.0.0.1:7450")  # config/zenoh/local.json5
EXIT_NO_PLAN = 3
EXIT_EXECUTION_FAILED = 4
EXIT_NO_ANSWER = 5
TERMINAL_STATES = {ExecutionState.DONE, ExecutionState.FAILED, ExecutionState.STOPPED,
                   ExecutionState.FALLEN}
HEARTBEAT_WAIT_S = 1.5  # [s] heartbeats come at 1 Hz
STACK_DAEMONS = ("planner", "gait", "sim", "viz")  # the units of stairs.target
# Counters an operator looks at first (by name or prefix); the others follow, sorted.
KEY_COUNTERS = ("frames_fused", "plans", "overruns", "rejected", "dropped", "errors",
                "callback_errors", "state_timeouts", "ticks")

COMMAND_HELP = {
    "goal": ("send a goal to the running stack and follow the walk to its end",
             "Ask the planner for a footstep plan to (X, Y) in the world frame, then follow\n"
             "the gait's execution: a progress bar (step k of n, state) on a terminal, one\n"
             "line per change otherwise.\n"
             "Exit codes: 0 goal reached, 3 no plan, 4 execution failed, stopped or fell,\n"
             "5 no answer (is the stack up? `stairs up`), 2 bad input."),
    "status": ("show each daemon's state, uptime and counters (from its heartbeat)",
               "Listen to the daemons' heartbeats for 1.5 s and print, per daemon, its state,\n"
               "uptime and every counter it reports (frames fused, plans, overruns, rejected\n"
               "messages, ...), then the gait's execution state. Exit 5 when no daemon\n"
               "answers."),
    "cancel": ("stop the walk in progress after the step being made",
               "Publish a Cancel: the gait finishes the step in progress and stands."),
}


@dataclass(frozen=True)
class ClientConfig:
    """A client's own configuration file (``--config``): its ``[bus]`` table."""

    bus: BusConfig = param(default_factory=BusConfig,
                           doc="the client's Zenoh session, as a daemon's [bus]")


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
    parser.add_argument("--config", default=None, metavar="FILE",
                        help="a TOML file with the client's [bus] table (zenoh_config, "
                             "credentials, connect, ...), as the daemons' configs have")
    parser.add_argument("--zenoh-config", default=None, metavar="FILE",
                        help="a Zenoh json5 config, e.g. config/zenoh/secure-local.json5")
    parser.add_argument("--credentials", default=None, metavar="FILE",
                        help="this client's NAME.credentials (NAME.pem, NAME.key and ca.pem "
                             "beside it); default $STAIRS_ZENOH_CREDENTIALS")


def client_bus(args: argparse.Namespace) -> tuple[BusConfig, str]:
    """The client's session settings and the folder relative paths are relative to.

    Defaults, then ``--config``'s ``[bus]``, then the command line (``--robot`` if not
    the default, ``--connect``, ``--zenoh-config``, ``--credentials``); without any
    endpoint, the local stack's ports.

    Raises:
        protocol.errors.ConfigError: the file is missing, not TOML, or has a bad field.
    """
    config_file = getattr(args, "config", None)
    bus = load_config(ClientConfig, config_file).bus if config_file else BusConfig()
    base_dir = os.path.dirname(os.path.abspath(config_file)) if config_file else ""
    changes: dict[str, Any] = {}
    if args.robot != "nao" or not config_file:
        changes["robot"] = args.robot
    if args.connect:
        changes["connect"] = tuple(args.connect)
    elif not bus.connect:
        changes["connect"] = DEFAULT_ENDPOINTS
    for name in ("zenoh_config", "credentials"):
        value = getattr(args, name, None)
        if value:  # a path on the command line is the shell's, not the file's
            changes[name] = os.path.abspath(value)
    bus = dataclasses.replace(bus, **changes)
    bus.validate()
    return bus, base_dir


@contextlib.contextmanager
def _client(args: argparse.Namespace) -> Iterator[tuple[Any, Keys, Bus]]:
    """A session on the stack's endpoints, its keys and a bus; closed on exit."""
    bus_config, base_dir = client_bus(args)
    keys = Keys(robot=bus_config.robot)
    session = open_session(bus_config, base_dir)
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


class GoalProgress:
    """Execution progress of one plan: a bar redrawn in place on a terminal, lines otherwise.

    ``tty`` false (a pipe, a log file): one line per change of state or step,
    as before. ``tty`` true: one line rewritten with a carriage return,
    ``[#####-----] step 3/8 executing 4.2 s``, ended with a newline by
    :meth:`close`.
    """

    def __init__(self, stream: TextIO, tty: bool, width: int = 80,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.stream = stream
        self.tty = tty
        self.width = max(30, width)
        self.clock = clock
        self.started = clock()
        self._shown = ""  # the last plain line printed
        self._last_index = -1  # the last step seen in progress
        self._drawn = 0  # characters of the bar on screen

    def _index(self, status: ExecutionStatus) -> int:
        """The step in progress; a plan that ended early reports -1: the last one seen."""
        if status.state in TERMINAL_STATES and status.state != ExecutionState.DONE \
                and status.step_index < 0:
            return self._last_index
        return status.step_index

    def completed_steps(self, status: ExecutionStatus) -> int:
        """Footsteps finished: all once done, the ones before the step in progress otherwise."""
        if status.state == ExecutionState.DONE:
            return status.steps_total
        return max(0, min(self._index(status), status.steps_total))

    def step_label(self, status: ExecutionStatus) -> str:
        """``step k/n``: the step being made (1-based; where it ended), n once done, 0 before."""
        index = self._index(status)
        if status.state == ExecutionState.DONE:
            k = status.steps_total
        elif index < 0:
            k = 0
        else:
            k = min(index + 1, status.steps_total)
        return f"step {k}/{status.steps_total}"

    def line(self, status: ExecutionStatus) -> str:
        """The plain line of ``status`` (no terminal)."""
        return (f"  {status.state.value}: {self.step_label(status)}"
                + (f" ({status.detail})" if status.detail else ""))

    def bar(self, status: ExecutionStatus, elapsed_s: float) -> str:
        """The one-line progress view of ``status`` after ``elapsed_s`` [s]."""
        total = max(status.steps_total, 1)
        label = (f" {self.step_label(status)} {status.state.value} {elapsed_s:.1f} s"
                 + (f" ({status.detail})" if status.detail else ""))
        cells = max(10, min(30, self.width - 45))  # fixed for the run: the bar never jumps
        filled = round(cells * self.completed_steps(status) / total)
        return ("[" + "#" * filled + "-" * (cells - filled) + "]" + label)[:self.width - 1]

    def update(self, status: ExecutionStatus) -> None:
        """Show ``status``: redraw the bar, or print a line when it says something new."""
        if status.state == ExecutionState.EXECUTING and status.step_index >= 0:
            self._last_index = status.step_index
        if self.tty:
            text = self.bar(status, self.clock() - self.started)
            self.stream.write("\r" + text + " " * max(0, self._drawn - len(text)))
            self._drawn = len(text)
        else:
            text = self.line(status)
            if text == self._shown:
                return
            self.stream.write(text + "\n")
        self._shown = text
        self.stream.flush()

    def close(self) -> None:
        """End the bar's line (nothing to do for plain lines)."""
        if self.tty and self._drawn:
            self.stream.write("\n")
            self.stream.flush()
            self._drawn = 0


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
        # a walk the planner replans goes on under later plans of the same goal
        ours: set[str] = set()
        bus.subscribe(keys.plan, FootstepPlan,
                      lambda _e, p: ours.add(p.plan_id) if p.goal_id == goal.goal_id else None)
        feet = bus.latest(keys.gait_state, GaitState)
        print(f"goal {goal.goal_id}: ({goal.x:.3f}, {goal.y:.3f}) radius {goal.radius:.2f} m",
              flush=True)
        reply = send_goal(session, keys, goal, args.plan_timeout)
        if reply is None:
            print("stairs goal: no answer from a planner (is the stack running? `stairs up`)",
                  file=sys.stderr)
            return EXIT_NO_ANSWER
        if not reply.accepted:
            print(f"no plan: {reply.reason}")
            return EXIT_NO_PLAN
        print(f"plan {reply.plan_id}: {reply.steps} steps, tree {reply.tree_size}, "
              f"{reply.planning_time_ms:.0f} ms", flush=True)
        if args.no_follow:
            return 0
        progress = GoalProgress(sys.stdout, tty=sys.stdout.isatty(),
                                width=shutil.get_terminal_size().columns)
        deadline = time.monotonic() + args.timeout
        stage_done: tuple[str, float] | None = None  # (plan, since) a stage ended short
        try:
            while time.monotonic() < deadline:
                changed.wait(0.5 if not progress.tty else 0.2)
                changed.clear()
                mine = [s for s in statuses if s.plan_id == reply.plan_id or s.plan_id in ours]
                if not mine:
                    continue
                last = mine[-1]
                progress.update(last)
                if last.state == ExecutionState.DONE and not _in_goal(feet.get(), goal):
                    # a stage of the walk ended short of the goal: the next one follows
                    stage_done = stage_done or (last.plan_id, time.monotonic())
                    if stage_done[0] == last.plan_id and \
                            time.monotonic() - stage_done[1] < STAGE_WAIT_S:
                        continue
                if last.state in TERMINAL_STATES:
                    progress.close()
                    if last.state == ExecutionState.DONE:
                        print(f"goal reached: {last.steps_total} steps in "
                              f"{time.monotonic() - progress.started:.1f} s")
                        return 0
                    print(f"{last.state.value} at {progress.step_label(last)}"
                          + (f": {last.detail}" if last.detail else ""))
                    return EXIT_EXECUTION_FAILED
        finally:
            progress.close()
        print(f"stairs goal: no end of execution within {args.timeout:.0f} s", file=sys.stderr)
        return EXIT_NO_ANSWER


STAGE_WAIT_S = 20.0  # [s] a walk in stages: the planner's next stage starts within this


def _in_goal(state: GaitState | None, goal: Goal) -> bool:
    """Whether the gait's feet midpoint stands in the goal circle (unknown: yes)."""
    if state is None:
        return True
    mid = 0.5 * (np.asarray(state.left_foot[:2]) + np.asarray(state.right_foot[:2]))
    return math.hypot(float(mid[0]) - goal.x, float(mid[1]) - goal.y) <= goal.radius + 0.01


def ordered_counters(counters: dict[str, int]) -> list[tuple[str, int]]:
    """Counters with the ones an operator looks at first (:data:`KEY_COUNTERS`) in front."""
    def rank(name: str) -> tuple[int, str]:
        for i, key in enumerate(KEY_COUNTERS):
            if name == key or name.startswith(key):
                return i, name
        return len(KEY_COUNTERS), name

    return sorted(counters.items(), key=lambda item: rank(item[0]))


def format_heartbeat(hb: Heartbeat, width: int = 100) -> list[str]:
    """A daemon's line (name, state, uptime) and its counters, wrapped at ``width``."""
    lines = [f"{hb.sender:8s} {hb.state:10s} up {hb.uptime_s:8.1f} s"]
    line = "   "
    for name, value in ordered_counters(hb.counters):
        cell = f" {name}={value}"
        if len(line) + len(cell) > width and line.strip():
            lines.append(line)
            line = "   "
        line += cell
    if line.strip():
        lines.append(line)
    return lines


def _run_status(args: argparse.Namespace) -> int:
    with _client(args) as (_session, keys, bus):
        heartbeats: dict[str, Heartbeat] = {}
        status = bus.latest(keys.execution_status, ExecutionStatus)
        bus.subscribe(keys.heartbeats, Heartbeat,
                      lambda _e, hb: heartbeats.__setitem__(hb.sender, hb))
        time.sleep(HEARTBEAT_WAIT_S)
        if not heartbeats:
            print("no daemon answered (is the stack running? `stairs up`)")
            return EXIT_NO_ANSWER
        width = shutil.get_terminal_size().columns if sys.stdout.isatty() else 100
        for _name, hb in sorted(heartbeats.items()):
            for line in format_heartbeat(hb, width):
                print(line)
        silent = [name for name in STACK_DAEMONS if name not in heartbeats]
        if silent:  # e.g. the simulator restarting: why the robot does not move
            print(f"no heartbeat from: {', '.join(silent)} (not running, or not reachable)")
        last = status.get()
        if last is not None:
            print(f"execution: {last.state} plan {last.plan_id or '-'} step {last.step_index}/"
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
