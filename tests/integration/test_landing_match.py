"""The judge's landings paired with the plan: a support foot rocking on its edge is no step."""

from __future__ import annotations

import pytest

from robot_sim.landing_match import match_landings

START = {"left": (0.0, 0.055, 0.0, 0.0), "right": (0.0, -0.055, 0.0, 0.0)}
STEPS = [("left", 0.10, 0.055, 0.0, 0.0), ("right", 0.20, -0.055, 0.0, 0.0),
         ("left", 0.30, 0.055, 0.0, 0.0)]


def _landing(side, x, y, t, yaw=0.0):
    return {"side": side, "x": x, "y": y, "z": 0.0, "yaw": yaw, "t": t}


def test_a_rocking_support_foot_does_not_shift_the_steps_after_it():
    landings = [_landing("left", 0.101, 0.055, 1.0),
                _landing("left", 0.102, 0.056, 1.4),  # the support foot rocked: no step
                _landing("right", 0.199, -0.055, 1.5), _landing("left", 0.301, 0.055, 2.0)]
    match = match_landings(START, STEPS, landings)
    assert match.rocks == 1
    assert [m["t"] for m in match.landings] == [1.0, 1.5, 2.0]


def test_a_short_step_that_landed_short_is_still_a_step():
    steps = [("left", 0.015, 0.055, 0.0, 0.0)]  # a 1.5 cm step that came down 9 mm short
    match = match_landings(START, steps, [_landing("left", 0.006, 0.055, 1.0)])
    assert match.rocks == 0 and len(match.landings) == 1


@pytest.mark.parametrize("missing", [1, 2])
def test_pairing_stops_at_the_first_step_without_a_landing(missing):
    landings = [_landing("left", 0.10, 0.055, 1.0), _landing("right", 0.20, -0.055, 1.5),
                _landing("left", 0.30, 0.055, 2.0)][:3 - missing]
    assert len(match_landings(START, STEPS, landings).landings) == 3 - missing
