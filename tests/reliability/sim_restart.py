"""The simulator (the robot's drivers) restarted while the planner and gait run: used by tests and bench.

:func:`sim_restart_trial` stops the simulator of a standing :class:`WalkingStack`
with SIGTERM, and while it is down checks what an operator sees: the other
daemons still run, ``stairs status`` names the silent daemon, a goal is
refused with the reason. Then a new simulator starts on the same port (its
clock starts again from tick 0, the robot standing where the scenario puts
it), and the trial checks that the gait follows the new robot (a fresh
GaitState) and that a new goal walks to its end.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field

from protocol import ExecutionState

from .harness import ROOT, wait_until
from .walking_stack import WalkingStack

CONTROL_PERIOD_S = 0.01  # [s] the robot's tick (GaitState.tick counts them)


@dataclass
class SimRestartTrial:
    """What one simulator-restart trial saw."""

    down_s: float = 0.0  # [s] the simulator was down
    crashed: list[str] = field(default_factory=list)  # daemons that died meanwhile
    status_exit: int = -1  # `stairs status` while the simulator was down
    status_names_sim: bool = False  # ... said that no heartbeat came from the simulator
    goal_reason_while_down: str = ""  # the planner's answer to a goal then
    goal_accepted_while_down: bool = False
    gait_state_after_s: float | None = None  # [s] restart to the gait's first new GaitState
    new_goal_state: str = ""  # the walk after the restart
    new_goal_detail: str = ""
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """Nothing crashed, the operator was told why, and the robot walked afterwards."""
        return not self.problems


def _status(stack: WalkingStack) -> subprocess.CompletedProcess[str]:
    connect = [arg for port in stack.ports.values()
               for arg in ("--connect", f"tcp/127.0.0.1:{port}")]
    env = dict(os.environ)
    env.pop("STAIRS_ZENOH_CREDENTIALS", None)
    return subprocess.run([sys.executable, "-m", "runtime.cli", "status", *connect],
                          capture_output=True, text=True, timeout=60, cwd=ROOT, env=env)


def sim_restart_trial(stack: WalkingStack, goal: tuple[float, float], down_s: float = 3.0,
                      step_time_s: float = 0.8, ran_s: float = 30.0) -> SimRestartTrial:
    """Stop the simulator of a standing stack for ``down_s`` [s], restart it, walk to ``goal``.

    The old simulator first runs ``ran_s`` [s] of its clock: a gait that waited for the
    new robot's clock to pass the old one's would stay silent longer than the 20 s the
    trial gives it, whatever the host's load.
    """
    trial = SimRestartTrial(down_s=down_s)
    wait_until(lambda: stack.gait is not None and stack.gait.tick * CONTROL_PERIOD_S >= ran_s,
               10 * ran_s, f"{ran_s:.0f} s of the robot's clock")
    sim = stack.children["sim"]
    sim.stop(signal.SIGTERM)
    stopped = time.monotonic()
    time.sleep(1.5)  # the heartbeats the simulator sent have aged out of `stairs status`
    status = _status(stack)
    trial.status_exit = status.returncode
    trial.status_names_sim = any(line.startswith("no heartbeat from") and "sim" in line
                                 for line in status.stdout.splitlines())
    reply = stack.send_goal(*goal, timeout_s=30.0)
    trial.goal_accepted_while_down = bool(reply is not None and reply.accepted)
    trial.goal_reason_while_down = "no answer" if reply is None else reply.reason
    time.sleep(max(0.0, stopped + down_s - time.monotonic()))
    trial.crashed = [f"{name} (exit {child.proc.returncode})"
                     for name, child in stack.children.items()
                     if name != "sim" and child.proc.poll() is not None]
    if trial.status_exit != 0 or not trial.status_names_sim:
        trial.problems.append(f"stairs status did not name the simulator: {status.stdout!r}")
    if trial.goal_accepted_while_down:
        trial.problems.append("a goal was accepted while the robot was gone")
    elif not trial.goal_reason_while_down or reply is None:
        trial.problems.append(f"the goal while down got no reason: {reply}")
    if trial.crashed:
        trial.problems.append(f"crashed: {trial.crashed}")
        return trial
    stack.children.pop("sim").close()
    seen_before = stack.gait
    stack._start("sim").wait_ready(240)
    restarted = time.monotonic()
    deadline = restarted + 20.0
    while time.monotonic() < deadline and stack.gait is seen_before:
        time.sleep(0.05)
    if stack.gait is not seen_before:
        trial.gait_state_after_s = round(time.monotonic() - restarted, 2)
    else:
        trial.problems.append("no GaitState within 20 s of the simulator's restart")
    mark = stack.status_count()
    reply = stack.send_goal(*goal, timeout_s=60.0)
    if reply is None or not reply.accepted:
        trial.problems.append(f"after the restart the goal was not accepted: {reply}")
        return trial
    end = stack.wait_walk_end(mark, reply.steps * 2 * step_time_s + 20.0)
    trial.new_goal_state = "no end" if end is None else end.state.value
    trial.new_goal_detail = "" if end is None else end.detail
    if end is None or end.state != ExecutionState.DONE:
        trial.problems.append(f"after the restart the walk ended {trial.new_goal_state}: "
                              f"{trial.new_goal_detail}")
    return trial
