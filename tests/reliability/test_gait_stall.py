"""The gait loop hangs inside a tick mid-swing: no watchdog ping, and the robot does not stay on one foot.

The simulator runs as a child process (live clock, the referee on); the gait
daemon runs in-process with a notify socket in systemd's place and its tick
wrapped so that the test can hang it. A plan is sent straight to the gait; in
the second swing a tick blocks. Checked:

- the watchdog pings stop while the tick hangs (systemd would restart the daemon);
- the simulated robot's driver takes over after ``command_loss.timeout_s`` without a
  command and puts the lifted foot down: both feet loaded within 1.5 s of robot
  time after the last command, no fall (its own flag and the referee's);
- released, the gait finds the robot's clock ran on without it: the walk is failed
  ("control loop stalled"), it commands nothing until the joints are still, then
  holds them; the driver follows it again; and a new plan from where the feet now
  are is walked to its end.
"""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from protocol import (
    ExecutionState,
    ExecutionStatus,
    FootstepPlan,
    GaitState,
    Heartbeat,
    Keys,
    RobotState,
    Support,
)
from runtime.bus import Bus
from runtime.config import load_config
from runtime.daemons.gait import GaitDaemon, GaitDaemonConfig
from runtime.service import BusConfig, open_session

from .bad_plans import plan_from
from .harness import DaemonProcess, NotifyListener, free_port, sim_args, wait_until
from .walking_stack import FLAT_WALK

WATCHDOG_USEC = 600_000  # [us] pings every 0.3 s while healthy
PERIOD_S = 0.01  # [s] the robot's control period
DOUBLE_SUPPORT_WITHIN_S = 1.5  # [s] robot time from the last command: timeout 0.3 + lowering
MID_SWING_S = 0.1  # [s] into the second swing, the tick hangs


class Hang:
    """Wraps the gait's tick: once engaged, the next call blocks until released."""

    def __init__(self) -> None:
        self.engaged = threading.Event()
        self.released = threading.Event()
        self.entered_at: float | None = None  # [s] monotonic
        self.state_tick = -1  # the robot state the hung tick was to answer

    def wrap(self, tick: Any) -> Any:
        def hung(state: RobotState) -> None:
            if self.engaged.is_set() and not self.released.is_set():
                self.state_tick = state.tick
                self.entered_at = time.monotonic()
                self.released.wait(30.0)  # bounded: the test releases it long before
            tick(state)
        return hung


class Robot:
    """What the test hears from the robot and the gait."""

    def __init__(self, bus: Bus, keys: Keys) -> None:
        self.states: list[tuple[int, bool, bool, bool]] = []  # tick, left, right, fallen
        self.gait: list[GaitState] = []
        self.statuses: list[ExecutionStatus] = []
        self.sim_beat: Heartbeat | None = None
        self.lock = threading.Lock()
        bus.subscribe(keys.robot_state, RobotState, self._on_state)
        bus.subscribe(keys.gait_state, GaitState, lambda _e, g: self._add(self.gait, g))
        bus.subscribe(keys.execution_status, ExecutionStatus,
                      lambda _e, s: self._add(self.statuses, s))
        bus.subscribe(keys.heartbeat("sim"), Heartbeat, self._on_beat)

    def _add(self, items: list[Any], item: Any) -> None:
        with self.lock:
            items.append(item)

    def _on_state(self, _envelope: Any, state: RobotState) -> None:
        self._add(self.states, (state.tick, bool(state.left_contact),
                                bool(state.right_contact), bool(state.fallen)))

    def _on_beat(self, _envelope: Any, beat: Heartbeat) -> None:
        with self.lock:
            self.sim_beat = beat

    def counter(self, name: str) -> int:
        with self.lock:
            return 0 if self.sim_beat is None else int(self.sim_beat.counters.get(name, 0))

    def sim_state_word(self) -> str:
        with self.lock:
            return "" if self.sim_beat is None else self.sim_beat.state

    def last_gait(self) -> GaitState | None:
        with self.lock:
            return self.gait[-1] if self.gait else None

    def status_since(self, count: int) -> list[ExecutionStatus]:
        with self.lock:
            return list(self.statuses[count:])


def walk(bus: Bus, keys: Keys, robot: Robot, target: tuple[float, float], plan_id: str
         ) -> FootstepPlan:
    """Send a plan of the shipped planner from where the gait says the feet are."""
    feet = robot.last_gait()
    assert feet is not None
    plan = plan_from(np.asarray(feet.left_foot), np.asarray(feet.right_foot), target=target,
                     plan_id=plan_id)
    bus.publisher(keys.plan, FootstepPlan).put(plan)
    return plan


def test_a_gait_tick_hung_mid_swing_leaves_the_robot_standing_on_both_feet(tmp_path: Path):
    sim_port, gait_port = free_port(), free_port()
    judge_file = tmp_path / "judge.json"
    sim = DaemonProcess("sim", sim_args(FLAT_WALK, clock="live",
                                        extra=["--judge-out", str(judge_file)]),
                        sim_port, tmp_path, peers=[gait_port])
    listener = NotifyListener(tmp_path / "notify.sock")
    config = load_config(GaitDaemonConfig, "config/gait.toml", [
        f'bus.listen=["tcp/127.0.0.1:{gait_port}"]', f'bus.connect=["tcp/127.0.0.1:{sim_port}"]',
        'bus.zenoh_config=""'])
    daemon = GaitDaemon(config, notifier=listener.notifier(WATCHDOG_USEC))
    hang = Hang()
    daemon.tick = hang.wrap(daemon.tick)  # type: ignore[method-assign]
    thread = threading.Thread(target=daemon.run, daemon=True)
    session = None
    try:
        sim.wait_ready(120)
        thread.start()
        session = open_session(BusConfig(connect=(f"tcp/127.0.0.1:{sim_port}",
                                                  f"tcp/127.0.0.1:{gait_port}")))
        keys = Keys("nao")
        bus = Bus(session, keys, "test")
        robot = Robot(bus, keys)
        wait_until(lambda: daemon.state_word == "ready" and robot.last_gait() is not None, 90,
                   "the gait ready and standing")
        time.sleep(0.3)  # the test's plan publisher reaches the gait
        walk(bus, keys, robot, (0.6, 0.0), "first")

        def in_second_swing() -> bool:
            gait = robot.last_gait()
            return (daemon.exec_state == ExecutionState.EXECUTING and daemon.step_index() >= 1
                    and gait is not None and gait.support != Support.DOUBLE)

        wait_until(in_second_swing, 30, "the second swing", period=0.005)
        time.sleep(MID_SWING_S)  # the foot well off the floor (a 0.3 s swing)
        hang.engaged.set()
        wait_until(lambda: hang.entered_at is not None, 5, "the tick to hang")
        assert hang.entered_at is not None
        hung_at = hang.entered_at
        wait_until(lambda: robot.counter("command_losses") >= 1, 10,
                   "the simulator's driver to take over")
        time.sleep(2.5)  # the foot comes down, the robot stands
        assert listener.pings_between(hung_at + WATCHDOG_USEC * 1e-6, time.monotonic()) == 0
        assert robot.sim_state_word().startswith("safe posture"), robot.sim_state_word()
        with robot.lock:
            after = [s for s in robot.states if s[0] >= hang.state_tick]
        assert after and not any(fallen for *_, fallen in after)
        assert not (after[0][1] and after[0][2]), "the hang did not come mid-swing"
        standing_from = None  # the robot tick from which both feet stayed loaded
        for tick, left, right, _ in after:
            if not (left and right):
                standing_from = None
            elif standing_from is None:
                standing_from = tick
        assert standing_from is not None, "the robot is not on both feet"
        assert (standing_from - hang.state_tick) * PERIOD_S <= DOUBLE_SUPPORT_WITHIN_S
        seen = len(robot.status_since(0))
        hang.released.set()  # the loop goes on: it must find the robot taken over
        wait_until(lambda: any(s.state == ExecutionState.FAILED and "control loop stalled"
                               in s.detail for s in robot.status_since(seen)), 10,
                   "the walk failed as stalled")
        wait_until(lambda: robot.sim_state_word().startswith("running"), 10,
                   "the driver following the gait again")
        assert daemon.stats["control_stalls"] == 1
        wait_until(lambda: listener.pings_between(time.monotonic() - 1.0, time.monotonic()),
                   5, "watchdog pings again")
        seen = len(robot.status_since(0))
        time.sleep(0.5)  # a fresh GaitState with the feet where they came to rest
        walk(bus, keys, robot, (0.3, 0.0), "after")
        wait_until(lambda: any(s.plan_id == "after" and s.state in (
            ExecutionState.DONE, ExecutionState.FAILED, ExecutionState.FALLEN,
            ExecutionState.STOPPED) for s in robot.status_since(seen)), 40,
            "the walk after the stall")
        ends = [s for s in robot.status_since(seen)
                if s.plan_id == "after" and s.state != ExecutionState.EXECUTING]
        assert ends and ends[0].state == ExecutionState.DONE, ends
    finally:
        hang.released.set()
        daemon.request_stop("test over")
        thread.join(10.0)
        if session is not None:
            session.close()
        sim.stop()
        sim.close()
        listener.close()
    assert not thread.is_alive()
    findings = json.loads(judge_file.read_text())
    assert not findings.get("fell"), findings

