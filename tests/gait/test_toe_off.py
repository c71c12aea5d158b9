"""Toe-off: which steps pivot on the toe, and how the pitch task comes back in the swing."""

import math

import numpy as np

from runtime.gait.params import GaitParams
from runtime.gait.plan import plan_from_steps
from runtime.gait.schedule import GaitSchedule
from runtime.gait.toe_off import ToeOffParams, toe_off_steps, toe_pivot


def stair_crossing(heading: float = 0.0):
    """A square stance, a 17 cm step up a 3 cm riser, the trailing foot up beside it."""
    c, s = math.cos(heading), math.sin(heading)

    def at(forward, lateral, z):
        return (c * forward - s * lateral, s * forward + c * lateral, z, heading)

    return plan_from_steps(at(0.0, 0.055, 0.0), at(0.0, -0.055, 0.0),
                           [("left", at(0.05, 0.055, 0.0)),    # short level step
                            ("right", at(0.22, -0.055, 0.03)),  # up, 17 cm ahead
                            ("left", at(0.25, 0.055, 0.03))],   # trailing: 17 cm behind
                           apex=0.02)


def test_only_the_trailing_foot_of_a_long_stance_toes_off():
    for heading in (0.0, 2.0, -2.7):
        assert toe_off_steps(stair_crossing(heading), behind=0.12) == frozenset({2})
    assert toe_off_steps(stair_crossing(), behind=0.2) == frozenset()


def test_the_pitch_comes_back_before_the_foot_moves_forward():
    plan = stair_crossing()
    params = ToeOffParams(enabled=True)
    schedule = GaitSchedule(plan, GaitParams().timing)
    steps = toe_off_steps(plan, 0.12)
    trailing = schedule.swings[2]
    shares = []
    for t in np.linspace(trailing.t_lift, trailing.t_land - 1e-6, 200):
        pivot = toe_pivot(schedule, float(t), steps, params)
        shares.append(None if pivot is None else pivot["left"])
    assert shares[0] == params.swing_share  # the heel may rise at lift-off
    kept = [share for share in shares if share is not None]
    assert kept == sorted(kept)  # the pitch task only comes back, never lets go again
    release = trailing.t_lift + params.release_end * (trailing.t_land - trailing.t_lift)
    times = np.linspace(trailing.t_lift, trailing.t_land - 1e-6, 200)
    assert all(share is None for share, t in zip(shares, times, strict=True) if t >= release)
    # the other swings and the double supports keep both soles flat
    for swing in schedule.swings[:2]:
        mid = 0.5 * (swing.t_lift + swing.t_land)
        assert toe_pivot(schedule, mid, steps, params) is None
    assert toe_pivot(schedule, trailing.t_lift - 0.05, steps, params) is None
    assert toe_pivot(schedule, trailing.t_lift + 0.01, steps,
                     ToeOffParams(enabled=False)) is None
