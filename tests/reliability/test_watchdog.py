"""The watchdog means something: one hung loop of a daemon and systemd's pings stop.

Each daemon runs in-process with a notify socket in systemd's place and a
0.6 s watchdog (pings every 0.3 s; a loop silent for 0.6 s outside a declared
bounded operation stops them). One loop at a time is made to hang (blocked
on an event the test holds) and the pings must stop; released, they resume.
"""

import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest

from protocol import FootPose, FootstepPlan, GaitState, Goal, Keys, Stance, Support, encode
from protocol.mapfile import save_map
from protocol.scenario import load_scenario
from runtime.bus import Bus
from runtime.config import load_config
from runtime.daemons.gait import GaitDaemon, GaitDaemonConfig
from runtime.daemons.planner import PlannerDaemon, PlannerDaemonConfig
from runtime.service import BusConfig, open_session

from .harness import NotifyListener, free_port, standing_robot_state, wait_until

WATCHDOG_USEC = 600_000  # pings every 0.3 s, a loop silent for 0.6 s stops them
SCENARIO = "config/scenarios/obstacle-avoidance.toml"


class Hang:
    """Wraps a function: while ``engaged`` each call blocks until released."""

    def __init__(self) -> None:
        self.engaged = threading.Event()
        self.released = threading.Event()
        self.entered = threading.Event()
        self.entered_at = 0.0

    def wrap(self, function: Callable[..., Any]) -> Callable[..., Any]:
        def hung(*args: Any, **kwargs: Any) -> Any:
            if self.engaged.is_set() and not self.released.is_set():
                self.entered_at = time.monotonic()
                self.entered.set()
                self.released.wait(30.0)  # bounded: the test releases it long before
            return function(*args, **kwargs)
        return hung


@pytest.fixture
def listener(tmp_path) -> Iterator[NotifyListener]:
    notify = NotifyListener(tmp_path / "notify.sock")
    yield notify
    notify.close()


def run_in_thread(daemon: Any) -> threading.Thread:
    thread = threading.Thread(target=daemon.run, daemon=True)
    thread.start()
    return thread


def stop(daemon: Any, thread: threading.Thread, hang: Hang) -> None:
    hang.released.set()
    daemon.request_stop("test over")
    thread.join(10.0)
    assert not thread.is_alive(), f"{daemon.name} did not stop"


def assert_pings_stop_and_resume(listener: NotifyListener, hang: Hang,
                                 trigger: Callable[[], None] | None = None,
                                 hung_after: float = 0.0) -> None:
    """Pings before the hang, none once it is noticed, again after the release.

    ``trigger`` makes the loop reach the hung call; ``hung_after`` [s] is the budget
    the loop declared for it.
    """
    before = time.monotonic()
    time.sleep(1.0)
    assert listener.pings_between(before, time.monotonic()) >= 2, "healthy: pinged"
    hang.engaged.set()
    if trigger is not None:
        trigger()
    wait_until(hang.entered.is_set, 10.0, "the loop to hang")
    # noticed within a stall limit plus a ping period (plus a declared budget)
    quiet_from = hang.entered_at + hung_after + 0.6 + 0.3 + 0.2
    time.sleep(max(0.0, quiet_from - time.monotonic()) + 1.2)
    assert listener.pings_between(quiet_from, time.monotonic()) == 0, "a hung loop: no pings"
    hang.released.set()
    released = time.monotonic()
    time.sleep(1.0)
    assert listener.pings_between(released, time.monotonic()) >= 1, "pings resume"


def planner_config(tmp_path, source: str, *extra: str) -> PlannerDaemonConfig:
    overrides = [f'bus.listen=["tcp/127.0.0.1:{free_port()}"]', 'bus.zenoh_config=""', *extra]
    if source == "file":
        save_map(tmp_path / "map.npz", load_scenario(SCENARIO).rasterise())
        overrides += ["map_source=file", f"map_file={tmp_path / 'map.npz'}",
                      "planner.feasibility.flatness_tolerance=0.0"]
    return load_config(PlannerDaemonConfig, "config/planner.toml", overrides)


@pytest.mark.parametrize("worker", ["mapping", "cleanup", "planning"])
def test_a_hung_planner_thread_stops_the_watchdog(tmp_path, listener, worker):
    config = planner_config(tmp_path, "depth" if worker == "cleanup" else "file")
    daemon = PlannerDaemon(config, base_dir="config",
                           notifier=listener.notifier(WATCHDOG_USEC))
    hang = Hang()
    if worker == "mapping":  # its 1 Hz map publication
        daemon.current_map = hang.wrap(daemon.current_map)  # type: ignore[method-assign]
    elif worker == "cleanup":  # each clean-up period
        daemon._newest_stamp = hang.wrap(daemon._newest_stamp)  # type: ignore[method-assign]
    else:  # the next goal
        daemon.handle_goal = hang.wrap(daemon.handle_goal)  # type: ignore[method-assign]
    thread = run_in_thread(daemon)
    session = None
    try:
        wait_until(lambda: daemon.state_word == "ready", 60, "planner ready")
        assert set(daemon.progress.names) >= {"main", "mapping", "planning"}
        trigger = None
        if worker == "planning":
            client = session = open_session(BusConfig(connect=tuple(config.bus.listen)))

            def trigger() -> None:
                threading.Thread(target=lambda: list(client.get(
                    Keys("nao").goal, payload=encode(Goal(x=1.0, y=0.0)), timeout=10.0)),
                    daemon=True).start()
        assert_pings_stop_and_resume(listener, hang, trigger)
    finally:
        stop(daemon, thread, hang)
        if session is not None:
            session.close()


def test_a_plan_is_watched_within_its_budget_then_counts_as_hung(tmp_path, listener,
                                                                 monkeypatch):
    """A plan may run ``plan_stall_s`` without beats; longer, the planning thread is hung."""
    import runtime.daemons.planner as planner_module

    hang = Hang()
    real = planner_module.Planner

    class StuckPlanner(real):  # type: ignore[misc, valid-type]
        plan = hang.wrap(real.plan)

    monkeypatch.setattr(planner_module, "Planner", StuckPlanner)
    config = planner_config(tmp_path, "file", "plan_stall_s=1.5")
    daemon = PlannerDaemon(config, base_dir="config", notifier=listener.notifier(WATCHDOG_USEC))
    thread = run_in_thread(daemon)
    session = open_session(BusConfig(connect=tuple(config.bus.listen)))
    stop_feet = threading.Event()
    try:
        wait_until(lambda: daemon.state_word == "ready", 60, "planner ready")
        keys = Keys("nao")
        feet = Bus(session, keys, "test").publisher(keys.gait_state, GaitState)

        def stand() -> None:
            while not stop_feet.wait(0.02):
                feet.put(GaitState(tick=1, support=Support.DOUBLE, com=np.array([0, 0, 0.22]),
                                   zmp=np.zeros(3), left_foot=np.array([0, 0.055, 0, 0.0]),
                                   right_foot=np.array([0, -0.055, 0, 0.0])))

        threading.Thread(target=stand, daemon=True).start()
        wait_until(lambda: daemon.gait_state.get() is not None, 10, "feet at the planner")
        threading.Thread(target=lambda: list(session.get(
            keys.goal, payload=encode(Goal(x=1.6, y=0.0)), timeout=20.0)), daemon=True).start()
        hang.engaged.set()
        wait_until(hang.entered.is_set, 10, "the plan to start")
        time.sleep(1.2)
        within = listener.pings_between(hang.entered_at + 0.2, time.monotonic())
        assert within >= 2, "a plan inside its budget is progress"
        time.sleep(max(0.0, hang.entered_at + 1.5 + 0.6 + 0.3 + 0.2 - time.monotonic()))
        quiet_from = time.monotonic()
        time.sleep(1.0)
        assert listener.pings_between(quiet_from, time.monotonic()) == 0, "past it: hung"
    finally:
        stop_feet.set()
        stop(daemon, thread, hang)
        session.close()


def gait_config() -> GaitDaemonConfig:
    return load_config(GaitDaemonConfig, "config/gait.toml", [
        f'bus.listen=["tcp/127.0.0.1:{free_port()}"]', 'bus.zenoh_config=""'])


@pytest.mark.parametrize("worker", ["control loop", "validation"])
def test_a_stalled_gait_loop_stops_the_watchdog(listener, monkeypatch, worker):
    import runtime.daemons.gait as gait_module

    hang = Hang()
    config = gait_config()
    daemon = GaitDaemon(config, notifier=listener.notifier(WATCHDOG_USEC))
    if worker == "control loop":
        daemon.tick = hang.wrap(daemon.tick)  # type: ignore[method-assign]
    else:
        monkeypatch.setattr(gait_module, "validate_plan", hang.wrap(gait_module.validate_plan))
    thread = run_in_thread(daemon)
    session = open_session(BusConfig(connect=tuple(config.bus.listen)))
    robot_stop = threading.Event()
    try:
        wait_until(lambda: daemon.state_word == "ready", 60, "gait ready")
        keys = Keys("nao")
        bus = Bus(session, keys, "test")
        states = bus.publisher(keys.robot_state, type(standing_robot_state(0)))

        def robot() -> None:  # the sensor cycle that drives the control loop
            tick = 0
            while not robot_stop.wait(0.01):
                tick += 1
                states.put(standing_robot_state(tick))

        threading.Thread(target=robot, daemon=True).start()
        wait_until(lambda: daemon.stats["ticks"] > 10, 20, "control ticks")
        if worker == "control loop":
            assert_pings_stop_and_resume(listener, hang)
        else:
            stance = Stance(left=FootPose(x=0.0, y=0.05, z=0.0, yaw=0.0),
                            right=FootPose(x=0.0, y=-0.05, z=0.0, yaw=0.0))
            plan = FootstepPlan(plan_id="stuck", start=stance, footsteps=[])
            plans = bus.publisher(keys.plan, FootstepPlan)
            # validation declares a 2 s budget per plan: silent beyond it, the thread is hung
            assert_pings_stop_and_resume(listener, hang, lambda: plans.put(plan),
                                         hung_after=2.0)
    finally:
        robot_stop.set()
        stop(daemon, thread, hang)
        session.close()
