"""Two hosts in network namespaces, the link between them cut mid-walk: for tests and bench.

The thesis' set-up: the off-board PC (planner) and the robot (gait daemon and
simulator) on one cable. Here two network namespaces joined by a veth pair,
192.0.2.10 (PC) and 192.0.2.20 (robot), the addresses of the shipped
``config/zenoh/pc.json5`` and ``robot.json5``, with their 3 s lease. The
operator's client (``link_cut_client.py``) runs on the robot's side. A trial:
a goal, the link taken down at a random moment of the walk (no FIN, no RST:
the cable pulled), the robot must stop in double support after the step in
progress when the lease expires; the link back up, a new goal must complete.

Needs root and iproute2; :func:`namespaces_available` says why not otherwise.
Nothing touches the host's own interfaces: both veth ends are born inside
the namespaces and vanish with them.
"""

from __future__ import annotations

import json
import os
import queue
import re
import shutil
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np

from protocol.mapfile import save_map
from protocol.scenario import load_scenario

from .harness import ROOT, DaemonProcess, gait_args, planner_args, sim_args
from .walking_stack import FLAT_WALK

ADDRESSES = {"pc": "192.0.2.10", "robot": "192.0.2.20"}  # as in config/zenoh/*.json5
PC_PORT, ROBOT_PORT = 7447, 7448  # [tcp] the shipped two-host configs' ports
GAIT_LOCAL, SIM_LOCAL = 7451, 7449  # [tcp] loopback inside the robot's namespace
OPERATOR_PORT = 7452  # [tcp] the operator's client on the robot's side, dialled by the planner
LEASE_MS = 3000  # the shipped two-host configs' lease
CLIENT = Path(__file__).with_name("link_cut_client.py")


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, text=True, timeout=10)


def namespaces_available() -> str:
    """'' when network namespaces can be made here, else why not."""
    if shutil.which("ip") is None:
        return "iproute2 (ip) is not installed"
    name = f"stairs-probe-{os.getpid()}"
    try:
        _ip("netns", "add", name)
    except subprocess.CalledProcessError as exc:
        return f"cannot create a network namespace: {exc.stderr.strip()}"
    subprocess.run(["ip", "netns", "del", name], capture_output=True, timeout=10)
    return ""


class TwoHosts:
    """Two namespaces joined by a veth pair; :meth:`cut` and :meth:`restore` the cable."""

    def __init__(self) -> None:
        self.names = {side: f"stairs-lc-{side}-{os.getpid()}" for side in ("pc", "robot")}
        self._created: list[str] = []

    def __enter__(self) -> TwoHosts:
        try:
            for ns in self.names.values():
                _ip("netns", "add", ns)
                self._created.append(ns)
            _ip("link", "add", "eth-pc", "netns", self.names["pc"], "type", "veth",
                "peer", "name", "eth-robot", "netns", self.names["robot"])
            for side, ns in self.names.items():
                _ip("-n", ns, "addr", "add", f"{ADDRESSES[side]}/24", "dev", f"eth-{side}")
                _ip("-n", ns, "link", "set", "lo", "up")
                _ip("-n", ns, "link", "set", f"eth-{side}", "up")
        except BaseException:
            self.__exit__()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        for ns in self._created:  # deleting a namespace deletes its end of the veth too
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=10)
        self._created.clear()

    def prefix(self, side: str) -> list[str]:
        """The command prefix that runs a process on ``side``."""
        return ["ip", "netns", "exec", self.names[side]]

    def cut(self) -> None:
        """Pull the cable: both ends down, nothing more reaches the other side."""
        for side, ns in self.names.items():
            _ip("-n", ns, "link", "set", f"eth-{side}", "down")

    def restore(self) -> None:
        """Plug it back in."""
        for side, ns in self.names.items():
            _ip("-n", ns, "link", "set", f"eth-{side}", "up")


def zenoh_file(path: Path, listen: list[str], connect: list[str]) -> Path:
    """A peer-mode Zenoh config as the two-host ones (3 s lease, no multicast, no gossip).

    The dialling side retries a lost link every second at most (Zenoh doubles the wait
    up to 4 s by default: after a 10 s cut a goal sent at the restore found no fresh
    GaitState yet).
    """
    path.write_text(json.dumps({
        "mode": "peer", "listen": {"endpoints": listen},
        "connect": {"endpoints": connect, "retry": {"period_init_ms": 500,
                                                    "period_max_ms": 1000}},
        # gossip off, as in the secured configs: with it a robot-side peer learns the
        # PC's locators from the planner and may dial the PC itself (see TwoHostStack)
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {"shared_memory": {"enabled": False}, "link": {"tx": {"lease": LEASE_MS}}},
    }, indent=1))
    return path


def _bus_args(config: Path) -> list[str]:
    return ["--set", f"bus.zenoh_config={config}", "--set", "bus.listen=[]",
            "--set", "bus.connect=[]"]


class Operator:
    """The client process on the robot's side: commands in, events out (JSON lines)."""

    def __init__(self, hosts: TwoHosts, log: IO[str]) -> None:
        # the PC dials the robot's side, never the reverse (see TwoHostStack)
        endpoints = [f"tcp/127.0.0.1:{GAIT_LOCAL}", f"tcp/127.0.0.1:{SIM_LOCAL}",
                     f"listen:tcp/{ADDRESSES['robot']}:{OPERATOR_PORT}"]
        self.process = subprocess.Popen(
            [*hosts.prefix("robot"), sys.executable, str(CLIENT), *endpoints], cwd=ROOT,
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=log, text=True,
            env={**os.environ, "PYTHONUNBUFFERED": "1", "PYTHONPATH": str(ROOT)})
        self.events: queue.Queue[dict[str, Any]] = queue.Queue()
        self.seen: list[dict[str, Any]] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            try:
                event = json.loads(line)
            except json.JSONDecodeError:
                continue
            event["_t"] = time.monotonic()
            self.events.put(event)

    def send(self, **command: Any) -> None:
        """One command."""
        assert self.process.stdin is not None
        self.process.stdin.write(json.dumps(command) + "\n")
        self.process.stdin.flush()

    def wait_for(self, predicate: Any, timeout_s: float) -> dict[str, Any] | None:
        """The first event (seen before or within ``timeout_s``) matching ``predicate``."""
        for event in self.seen:
            if predicate(event):
                return event
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            try:
                event = self.events.get(timeout=left)
            except queue.Empty:
                return None
            self.seen.append(event)
            if predicate(event):
                return event
        return None

    def last(self, event_name: str) -> dict[str, Any] | None:
        """The newest event of that name seen so far (drains the queue first)."""
        while True:
            try:
                self.seen.append(self.events.get_nowait())
            except queue.Empty:
                break
        found = [e for e in self.seen if e["event"] == event_name]
        return found[-1] if found else None

    def close(self) -> None:
        """Quit (then kill if it does not)."""
        try:
            self.send(cmd="quit")
        except (BrokenPipeError, OSError):
            pass
        try:
            self.process.wait(5)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait(5)


class TwoHostStack:
    """Planner on the PC side; sim, gait and the operator on the robot's side."""

    def __init__(self, hosts: TwoHosts, log_dir: Path) -> None:
        self.hosts = hosts
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        scenario = load_scenario(FLAT_WALK)
        save_map(self.log_dir / "map.npz", scenario.rasterise())
        pc, robot = ADDRESSES["pc"], ADDRESSES["robot"]
        # Only the PC dials across the cable. With the robot's side dialling the PC too
        # (the two links of one transport), the gait stopped hearing the simulator on its
        # own loopback link for 8-10 s once the PC's lease expired, in 3 of 5 plain-Zenoh
        # runs (tests/reliability/zenoh_lease, MUTUAL=0: 0 of 8)
        planner_z = zenoh_file(self.log_dir / "planner.json5", [f"tcp/{pc}:{PC_PORT}"],
                               [f"tcp/{robot}:{ROBOT_PORT}", f"tcp/{robot}:{OPERATOR_PORT}"])
        gait_z = zenoh_file(self.log_dir / "gait.json5",
                            [f"tcp/{robot}:{ROBOT_PORT}", f"tcp/127.0.0.1:{GAIT_LOCAL}"], [])
        sim_z = zenoh_file(self.log_dir / "sim.json5", [f"tcp/127.0.0.1:{SIM_LOCAL}"],
                           [f"tcp/127.0.0.1:{GAIT_LOCAL}"])
        self.judge = self.log_dir / "judge.json"
        self.children = {
            "sim": DaemonProcess("sim", sim_args(FLAT_WALK, extra=["--judge-out",
                                                                   str(self.judge)]),
                                 SIM_LOCAL, self.log_dir, prefix=hosts.prefix("robot"),
                                 bus_args=_bus_args(sim_z)),
            "gait": DaemonProcess("gait", gait_args(scenario.start_midpoint()), GAIT_LOCAL,
                                  self.log_dir, prefix=hosts.prefix("robot"),
                                  bus_args=_bus_args(gait_z)),
            "planner": DaemonProcess("planner", planner_args(str(self.log_dir / "map.npz")),
                                     PC_PORT, self.log_dir, prefix=hosts.prefix("pc"),
                                     bus_args=_bus_args(planner_z)),
        }
        self._client_log = open(self.log_dir / "operator.log", "w")  # closed in close()
        self.operator: Operator | None = None

    def start(self) -> None:
        """Every daemon ready, then the operator."""
        for child in self.children.values():
            child.wait_ready(240)
        self.operator = Operator(self.hosts, self._client_log)
        if self.operator.wait_for(lambda e: e["event"] == "ready", 30) is None:
            raise AssertionError("the operator's client did not start")
        if self.operator.wait_for(lambda e: e["event"] == "support", 30) is None:
            raise AssertionError("no GaitState reached the operator")

    def close(self) -> dict[str, Any]:
        """Stop everything; the referee's findings."""
        if self.operator is not None:
            self.operator.close()
        for name in ("planner", "gait", "sim"):
            self.children[name].stop()
        for child in self.children.values():
            child.close()
        self._client_log.close()
        try:
            return dict(json.loads(self.judge.read_text()))
        except (OSError, ValueError):
            return {}


@dataclass
class CutTrial:
    """What one link-cut trial saw."""

    goal: tuple[float, float]
    steps_planned: int = 0
    cut_after_s: float = 0.0  # [s] after the first lift-off
    step_at_cut: int = -1
    stopped_after_cut_s: float = 0.0  # [s] cut to the terminal status
    final_state: str = ""
    detail: str = ""
    double_support_after: bool = False
    fallen: bool = False
    new_goal_done: bool = False
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """Stopped in double support, not fallen, then walked to a new goal."""
        return not self.problems


def link_cut_trial(stack: TwoHostStack, goal: tuple[float, float],
                   next_goal: tuple[float, float], rng: np.random.Generator,
                   step_time_s: float = 0.8) -> CutTrial:
    """Walk to ``goal``, cut the link at a random moment, restore, walk to ``next_goal``."""
    op = stack.operator
    assert op is not None
    trial = CutTrial(goal=goal)
    mark = len(op.seen)
    op.send(cmd="goal", x=goal[0], y=goal[1], timeout=60.0)
    reply = op.wait_for(lambda e: e["event"] == "reply" and op.seen.index(e) >= mark, 90)
    if reply is None or not reply["accepted"]:
        trial.problems.append(f"goal not accepted: {reply}")
        return trial
    plan_id, trial.steps_planned = reply["plan_id"], reply["steps"]
    first = op.wait_for(lambda e: e["event"] == "status" and e["plan_id"] == plan_id
                        and e["state"] == "executing" and e["step_index"] >= 0, 30)
    if first is None:
        trial.problems.append("the walk did not start")
        return trial
    # any moment of the walk that leaves at least the lease to stop in
    walk_s = max(0.2, trial.steps_planned * step_time_s - LEASE_MS / 1000.0 - step_time_s)
    trial.cut_after_s = float(rng.uniform(0.0, walk_s))
    time.sleep(max(0.0, first["_t"] + trial.cut_after_s - time.monotonic()))
    current = op.last("status")
    trial.step_at_cut = current["step_index"] if current else -1
    cut_at = time.monotonic()
    stack.hosts.cut()
    try:
        end = op.wait_for(lambda e: e["event"] == "status" and e["plan_id"] == plan_id
                          and e["state"] in ("stopped", "done", "failed", "fallen"),
                          LEASE_MS / 1000.0 + 3 * step_time_s + 5.0)
        if end is None:
            trial.problems.append("the robot did not stop")
            return trial
        trial.stopped_after_cut_s = end["_t"] - cut_at
        trial.final_state, trial.detail = end["state"], end["detail"]
        if end["state"] == "stopped" and "planner lost" not in end["detail"]:
            trial.problems.append(f"stopped for another reason: {end['detail']}")
        elif end["state"] not in ("stopped", "done"):
            trial.problems.append(f"ended {end['state']}: {end['detail']}")
        time.sleep(0.3)
        support = op.last("support")
        trial.double_support_after = support is not None and support["support"] == "double"
        if not trial.double_support_after:
            trial.problems.append(f"not in double support after the stop: {support}")
        trial.fallen = op.last("fallen") is not None
        if trial.fallen:
            trial.problems.append("fell")
            return trial
        match = re.search(r"after step (-?\d+)", trial.detail)
        if end["state"] == "stopped" and match is None:
            trial.problems.append(f"no step named in {trial.detail!r}")
    finally:
        stack.hosts.restore()
    mark = len(op.seen)
    op.send(cmd="goal", x=next_goal[0], y=next_goal[1], timeout=60.0)
    reply = op.wait_for(lambda e: e["event"] == "reply" and op.seen.index(e) >= mark, 90)
    if reply is None or not reply["accepted"]:
        trial.problems.append(f"after the restore the goal was not accepted: {reply}")
        return trial
    done = op.wait_for(lambda e: e["event"] == "status" and e["plan_id"] == reply["plan_id"]
                       and e["state"] in ("stopped", "done", "failed", "fallen"),
                       reply["steps"] * 2 * step_time_s + 20.0)
    trial.new_goal_done = done is not None and done["state"] == "done"
    if not trial.new_goal_done:
        trial.problems.append(f"after the restore the goal ended {done}")
    trial.fallen = op.last("fallen") is not None
    if trial.fallen:
        trial.problems.append("fell")
    return trial
