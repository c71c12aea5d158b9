"""The simulated robot walking under its daemons, with faults injected: used by tests and bench.

:class:`WalkingStack` runs the simulator (judge on: the referee's ground truth
goes to a file, never to the daemons), the gait daemon and the planner (on the
scenario's map file) as child processes on a private loopback mesh, plus a
client session that follows ExecutionStatus, GaitState and RobotState.
:func:`planner_kill_trial` is one trial of "planner killed mid-walk":
a goal, SIGKILL at a random moment of the walk, the robot must finish the
step in progress and stand in double support; then the planner is restarted
and a new goal must complete.
"""

from __future__ import annotations

import json
import re
import signal
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from protocol import (
    ExecutionState,
    ExecutionStatus,
    GaitState,
    Goal,
    Heartbeat,
    Keys,
    RobotState,
    Support,
)
from protocol.mapfile import save_map
from protocol.scenario import load_scenario
from runtime.bus import Bus
from runtime.client import TERMINAL_STATES, send_goal
from runtime.service import BusConfig, open_session

from .harness import DaemonProcess, free_port, gait_args, planner_args, sim_args, wait_until

FLAT_WALK = str(Path(__file__).with_name("flat-walk.toml"))


class WalkingStack:
    """sim + gait + planner children and a client that watches the robot."""

    def __init__(self, log_dir: Path, scenario: str = FLAT_WALK, clock: str = "live",
                 planner_extra: tuple[str, ...] = ()) -> None:
        self.log_dir = Path(log_dir)
        self.scenario = load_scenario(scenario)
        self.map_file = self.log_dir / "map.npz"
        self.log_dir.mkdir(parents=True, exist_ok=True)
        save_map(self.map_file, self.scenario.rasterise())
        self.judge_file = self.log_dir / "judge.json"
        self.ports = {name: free_port() for name in ("sim", "gait", "planner")}
        self.planner_extra = planner_extra
        self.children: dict[str, DaemonProcess] = {}
        self._args = {
            "sim": sim_args(scenario, clock=clock, extra=["--judge-out", str(self.judge_file)]),
            "gait": gait_args(self.scenario.start_midpoint()),
        }
        self.session: Any = None
        self.status: list[ExecutionStatus] = []
        self.gait: GaitState | None = None
        self.robot_fallen = False
        self.heartbeats: dict[str, Heartbeat] = {}
        self._lock = threading.Lock()
        self.planner_starts = 0

    def _peers(self, name: str) -> list[int]:
        return [p for n, p in self.ports.items() if n != name]

    def _start(self, name: str) -> DaemonProcess:
        args = self._args.get(name) or planner_args(str(self.map_file), self.planner_extra)
        child = DaemonProcess(name, args, self.ports[name], self.log_dir, self._peers(name))
        self.children[name] = child
        return child

    def start(self) -> None:
        """Start the three daemons and the client; wait until every one is ready."""
        for name in ("sim", "gait", "planner"):
            self._start(name)
        self.planner_starts = 1
        for child in self.children.values():
            child.wait_ready(240)
        self.session = open_session(BusConfig(connect=tuple(
            f"tcp/127.0.0.1:{p}" for p in self.ports.values())))
        keys = self.keys = Keys("nao")
        bus = self.bus = Bus(self.session, keys, "faults")
        bus.subscribe(keys.execution_status, ExecutionStatus, self._on_status)
        bus.subscribe(keys.gait_state, GaitState, self._on_gait)
        bus.subscribe(keys.robot_state, RobotState, self._on_robot)
        bus.subscribe(keys.heartbeats, Heartbeat, self._on_heartbeat)
        wait_until(lambda: self.gait is not None, 30, "the gait's state")

    def _on_status(self, _e: Any, status: ExecutionStatus) -> None:
        with self._lock:
            self.status.append(status)

    def _on_gait(self, _e: Any, state: GaitState) -> None:
        self.gait = state

    def _on_robot(self, _e: Any, state: RobotState) -> None:
        if state.fallen:
            self.robot_fallen = True

    def _on_heartbeat(self, _e: Any, beat: Heartbeat) -> None:
        self.heartbeats[beat.sender] = beat

    def last_status(self) -> ExecutionStatus | None:
        """The newest ExecutionStatus."""
        with self._lock:
            return self.status[-1] if self.status else None

    def statuses_of(self, plan_id: str) -> list[ExecutionStatus]:
        """Every ExecutionStatus seen for ``plan_id``."""
        with self._lock:
            return [s for s in self.status if s.plan_id == plan_id]

    def status_count(self) -> int:
        """How many ExecutionStatus messages were seen so far (a mark for :meth:`wait_walk_end`)."""
        with self._lock:
            return len(self.status)

    def wait_walk_end(self, since: int, timeout_s: float) -> ExecutionStatus | None:
        """The first terminal ExecutionStatus after mark ``since``, whatever its plan.

        A walk may switch plans on the way (the planner replans while the robot walks;
        the gait continues the executing plan with the new one, whose id the status
        then carries): its end is the first terminal status after the walk's first
        ``executing`` one (the gait repeats the previous walk's end until then).
        """
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self._lock:
                later = self.status[since:]
            started = False
            for status in later:
                started = started or status.state == ExecutionState.EXECUTING
                if started and status.state in TERMINAL_STATES:
                    return status
            time.sleep(0.02)
        return None

    def midpoint(self) -> np.ndarray:
        """Where the robot's feet are (its own estimate): x, y."""
        assert self.gait is not None
        return 0.5 * (np.asarray(self.gait.left_foot[:2]) + np.asarray(self.gait.right_foot[:2]))

    def kill_planner(self) -> None:
        """SIGKILL the planner (no clean-up at all: its sockets close)."""
        child = self.children["planner"]
        child.proc.send_signal(signal.SIGKILL)
        child.proc.wait(10)

    def restart_planner(self) -> float:
        """Start a new planner on the same port; [s] until it was ready."""
        self.children.pop("planner").close()
        started = time.monotonic()
        self._start("planner").wait_ready(240)
        self.planner_starts += 1
        return time.monotonic() - started

    def send_goal(self, x: float, y: float, timeout_s: float = 60.0) -> Any:
        """A goal to the planner; its GoalReply (or None)."""
        return send_goal(self.session, self.keys, Goal(x=x, y=y, radius=0.1), timeout_s)

    def wait_end(self, plan_id: str, timeout_s: float) -> ExecutionStatus | None:
        """The terminal ExecutionStatus of ``plan_id`` (None after ``timeout_s``)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for status in self.statuses_of(plan_id):
                if status.state in TERMINAL_STATES:
                    return status
            time.sleep(0.02)
        return None

    def close(self) -> dict[str, Any]:
        """Stop everything (SIGTERM, bounded); the referee's findings."""
        if self.session is not None:
            self.session.close()
        for name in ("planner", "gait", "sim"):
            if name in self.children:
                self.children[name].stop(signal.SIGTERM)
        for child in self.children.values():
            child.close()
        try:
            return dict(json.loads(self.judge_file.read_text()))
        except (OSError, ValueError):
            return {}


@dataclass
class KillTrial:
    """What one planner-kill trial saw."""

    goal: tuple[float, float]
    steps_planned: int = 0
    kill_after_s: float = 0.0  # [s] after the walk started
    step_at_kill: int = -1
    final_state: str = ""
    final_step: int = -1
    detail: str = ""
    double_support_after: bool = False
    fallen: bool = False
    fell_after_restart: bool = False  # in the walk to the new goal, not in the stop
    restart_s: float = 0.0  # [s] planner restart to READY
    new_goal_done: bool = False
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """Stopped after the step in progress, in double support, not fallen, then walked."""
        return not self.problems


def planner_kill_trial(stack: WalkingStack, goal: tuple[float, float], next_goal: tuple[
        float, float], rng: np.random.Generator, step_time_s: float = 0.8) -> KillTrial:
    """One trial: walk to ``goal``, SIGKILL the planner mid-walk, restart, walk to ``next_goal``."""
    trial = KillTrial(goal=goal)
    mark = stack.status_count()
    reply = stack.send_goal(*goal)
    if reply is None or not reply.accepted:
        trial.problems.append(f"goal not accepted: {reply}")
        return trial
    trial.steps_planned = reply.steps
    plan_id = reply.plan_id
    wait_until(lambda: any(s.state == ExecutionState.EXECUTING and s.step_index >= 0
                           for s in stack.statuses_of(plan_id)), 30, "the first lift-off")
    walk_started = time.monotonic()
    # any moment of the walk but its last step (then there is nothing left to stop)
    walk_s = max(0.2, (reply.steps - 1) * step_time_s)
    trial.kill_after_s = float(rng.uniform(0.0, walk_s))
    time.sleep(max(0.0, walk_started + trial.kill_after_s - time.monotonic()))
    current = stack.last_status()
    trial.step_at_kill = current.step_index if current is not None else -1
    stack.kill_planner()
    end = stack.wait_walk_end(mark, 3 * step_time_s + 5.0)
    if end is None:
        trial.problems.append("the robot did not stop")
        trial.restart_s = stack.restart_planner()  # the next trial needs a planner
        return trial
    trial.final_state, trial.final_step, trial.detail = end.state.value, end.step_index, end.detail
    if end.state == ExecutionState.STOPPED:
        if "planner lost" not in end.detail:
            trial.problems.append(f"stopped for another reason: {end.detail}")
        # the step in progress is finished, no further one started ("stopping after step k")
        match = re.search(r"after step (-?\d+)", end.detail)
        kept = int(match.group(1)) if match else None
        # step numbers compare within the goal's own plan (a switched plan counts its own)
        same_plan = current is not None and current.plan_id == end.plan_id == plan_id
        if kept is None or (same_plan and kept > trial.step_at_kill + 1):
            trial.problems.append(f"stopped after step {kept}, killed during {trial.step_at_kill}")
    elif end.state != ExecutionState.DONE:
        trial.problems.append(f"ended {end.state.value}: {end.detail}")
    time.sleep(0.3)
    trial.double_support_after = stack.gait is not None and \
        stack.gait.support == Support.DOUBLE
    time.sleep(1.2)  # standing still: a stop that ends off balance falls within this
    if not trial.double_support_after:
        trial.problems.append("not in double support after the stop")
    trial.fallen = stack.robot_fallen
    if trial.fallen:
        trial.problems.append("fell")
        return trial
    trial.restart_s = stack.restart_planner()
    mark = stack.status_count()
    reply = stack.send_goal(*next_goal)
    if reply is None or not reply.accepted:
        trial.problems.append(f"after the restart the goal was not accepted: {reply}")
        return trial
    done = stack.wait_walk_end(mark, reply.steps * 2 * step_time_s + 20.0)
    trial.new_goal_done = done is not None and done.state == ExecutionState.DONE
    if not trial.new_goal_done:
        trial.problems.append(f"after the restart the goal ended {done}")
    trial.fallen = trial.fell_after_restart = stack.robot_fallen
    if trial.fallen:
        trial.problems.append("fell in the walk after the restart")
    return trial
