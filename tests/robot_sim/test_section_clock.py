"""Where the sim's loop time goes: the section clock and the heartbeat counters it feeds."""

from __future__ import annotations

import time

import numpy as np
import pytest

from robot_sim import model
from robot_sim.daemon import LOOP_SECTIONS
from robot_sim.section_clock import SectionClock
from tests.robot_sim.sim_harness import Harness


def _burn(seconds: float) -> None:
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        pass


def test_laps_charge_wall_and_cpu_time_to_their_sections():
    clock = SectionClock(("sleep", "work"))
    time.sleep(0.05)
    clock.lap("sleep")
    _burn(0.05)
    clock.lap("work")
    totals = clock.totals_us()
    assert totals["time_us.sleep"] >= 45_000
    assert totals["cpu_us.sleep"] < 20_000  # asleep: the thread used no CPU
    assert totals["time_us.work"] >= 45_000
    assert totals["cpu_us.work"] > 0
    clock.restart()
    time.sleep(0.02)
    clock.lap("sleep")  # the time before restart() is not charged again
    assert clock.totals_us()["time_us.sleep"] < totals["time_us.sleep"] + 40_000


def test_sections_are_named_once():
    with pytest.raises(ValueError):
        SectionClock(("physics", "physics"))
    with pytest.raises(ValueError):
        SectionClock(())


def test_sim_heartbeat_counters_say_where_each_period_went():
    harness = Harness("flat-10-steps.toml", 'clock="lockstep"', "camera.enabled=false")
    try:
        harness.next_state()
        for _ in range(20):
            harness.command(model.STAND_POSTURE)
        counters = harness.daemon.counters()
    finally:
        harness.close()
    assert counters["ticks"] == 20
    for section in LOOP_SECTIONS:
        assert f"time_us.{section}" in counters and f"cpu_us.{section}" in counters
    # 20 periods of 10 physics steps each: physics is charged, and most of the CPU
    physics_ms = counters["time_us.physics"] / 20 / 1e3
    assert 0.2 < physics_ms < 200.0
    cpu = np.array([counters[f"cpu_us.{s}"] for s in LOOP_SECTIONS if s != "wait"])
    assert counters["cpu_us.physics"] == cpu.max()
