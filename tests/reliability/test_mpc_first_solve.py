"""The MPC recovers from a failed very first solve: one solver per axis, set up once."""

import numpy as np
import pytest

from runtime.gait.mpc import AXES, VariableHeightMpc
from runtime.gait.params import MpcParams

PARAMS = MpcParams()
PERIOD = 0.01  # [s]


def standing_state() -> np.ndarray:
    """CoM above the ZMP at the nominal height, at rest (rows x, y, z)."""
    return np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0],
                     [PARAMS.com_height, 0.0, 0.0]])


def centres(mpc: VariableHeightMpc) -> np.ndarray:
    return np.zeros((mpc.n + 1, AXES))


@pytest.mark.parametrize("failing_axis", [0, 1, 2])
def test_failed_first_solve_on_one_axis_sets_up_each_solver_once(failing_axis):
    mpc = VariableHeightMpc(PARAMS, PERIOD, standing_state())
    # a CoM velocity no ZMP inside the box can catch: the first QP of this axis is infeasible
    mpc.state.values[failing_axis, 1] = 50.0  # [m/s]
    mpc.solve(0.0, centres(mpc))
    assert mpc.stats.failures == 1 and mpc.stats.last_status != "solved"
    mpc.state.values[:] = standing_state()
    reference = VariableHeightMpc(PARAMS, PERIOD, standing_state())
    for tick in range(1, 30):
        t = tick * PERIOD
        ours = mpc.solve(t, centres(mpc))
        theirs = reference.solve(t, centres(reference))
        assert mpc.stats.last_status == "solved"
        np.testing.assert_allclose(ours, theirs, atol=1e-8)
        assert len(mpc._solvers) == AXES, "one solver per axis, not one more per tick"
    assert mpc.stats.failures == 1


def test_failing_ticks_after_the_first_do_not_grow_the_solver_list():
    mpc = VariableHeightMpc(PARAMS, PERIOD, standing_state())
    mpc.state.values[0, 1] = 50.0  # [m/s] every solve fails on x, before y and z
    for tick in range(20):
        mpc.solve(tick * PERIOD, centres(mpc))
    assert mpc.stats.failures == 20
    assert len(mpc._solvers) == 1, "x is set up once; y and z wait for a solve that reaches them"
    mpc.state.values[:] = standing_state()
    mpc.solve(0.3, centres(mpc))
    assert mpc.stats.last_status == "solved" and len(mpc._solvers) == AXES
