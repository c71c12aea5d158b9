"""A gap in the robot states re-seats the base estimate: the gait daemon says so and counts it.

The base estimator does not integrate an update spanning more than
``max_update_dt_s`` (0.2 s): it re-seats the pose on a foot that stood through
the gap (``BasePoseEstimate.reseated``). The gait daemon used to drop that
reason; now it logs it (rate-limited, as the refusals) and counts it as
``estimates_reseated`` in its heartbeat. The daemon runs in-process on
loopback Zenoh; the test plays a robot standing still whose clock jumps 0.5 s.
"""

from __future__ import annotations

import logging
import time

import pytest

from protocol import Keys, RobotState
from runtime.bus import Bus

from .harness import gait_in_process, standing_robot_state, wait_until

GAP_TICKS = 50  # 0.5 s of robot time at 10 ms a tick: over max_update_dt_s (0.2 s)


def test_a_gap_in_robot_states_is_logged_and_counted_as_a_reseat(
        caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.WARNING)
    with gait_in_process() as (daemon, session):
        keys = Keys("nao")
        states = Bus(session, keys, "test").publisher(keys.robot_state, RobotState)

        def send(ticks: range) -> None:
            for tick in ticks:
                states.put(standing_robot_state(tick))
                time.sleep(0.01)

        send(range(1, 40))
        wait_until(lambda: daemon._estimated_tick >= 30, 20, "the estimate under way")
        assert daemon.stats["estimates_reseated"] == 0
        send(range(40 + GAP_TICKS, 80 + GAP_TICKS))
        wait_until(lambda: daemon._estimated_tick >= 70 + GAP_TICKS, 20, "states after the gap")
        counters = daemon.counters()
    assert counters["estimates_reseated"] == 1
    assert counters.get("estimates_refused", 0) == 0
    lines = [r.getMessage() for r in caplog.records if "re-seated" in r.getMessage()]
    assert len(lines) == 1, lines
    assert "(1 so far)" in lines[0] and "max_update_dt_s" in lines[0], lines[0]
