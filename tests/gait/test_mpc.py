"""The variable-height CoM IS-MPC alone (thesis Ch. 4): model, constraints, behaviour."""

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from runtime.gait.generator import GaitGenerator, run_offline
from runtime.gait.mpc import VariableHeightMpc, discretise
from runtime.gait.params import GaitParams, MpcParams
from runtime.gait.plan import plan_from_steps
from runtime.gait.schedule import start_stance_box
from tests.gait.conftest import flat_plan, stairs_plan

PARAMS = GaitParams()


def test_exact_discretisation_matches_numerical_integration():
    omega, g, dt = 6.68, 9.81, 0.01
    ad, bd, dz = discretise(omega, g, dt)
    state = np.array([0.02, -0.1, 0.01])
    u = 0.3

    def rhs(_t, s):
        return [s[1], omega**2 * (s[0] - s[2]) - g, u]

    ref = solve_ivp(rhs, (0.0, dt), state, rtol=1e-12, atol=1e-12).y[:, -1]
    assert np.allclose(ad @ state + bd * u + dz, ref, atol=1e-10)


def test_zmp_stays_in_the_box_and_com_settles_on_flat_ground():
    plan = flat_plan(n=10, step=0.08)
    traj = run_offline(plan, PARAMS)
    assert traj.failures == 0
    assert np.all(np.isfinite(traj.com)) and np.all(np.isfinite(traj.zmp))
    gen = GaitGenerator(plan, PARAMS)
    centres = gen.schedule.zmp_centres(traj.t)
    half = np.asarray(PARAMS.mpc.shrunk_box()) / 2
    # (4.18) holds at every 10 ms control instant, not only at the 60 ms samples
    assert np.all(np.abs(traj.zmp - centres) <= half + 1e-6)
    final_mid = 0.5 * (plan.final_poses()[0][:3] + plan.final_poses()[1][:3])
    assert np.allclose(traj.com[-1, :2], final_mid[:2], atol=5e-3)
    assert traj.com[-1, 2] == pytest.approx(PARAMS.mpc.com_height, abs=2e-3)
    # the CoM actually walks: it passes every footstep's x
    assert traj.com[:, 0].max() > 0.95 * final_mid[0]


def test_com_and_zmp_climb_with_the_stairs():
    traj = run_offline(stairs_plan(riser=0.04), PARAMS)
    assert traj.failures == 0
    assert traj.zmp[0, 2] == pytest.approx(0.0, abs=1e-6)
    assert traj.zmp[-1, 2] == pytest.approx(0.04, abs=2e-3)  # on the upper step
    assert traj.com[-1, 2] == pytest.approx(0.04 + PARAMS.mpc.com_height, abs=3e-3)
    assert np.all(np.diff(traj.com[:, 2]) > -1e-3)  # no dip while climbing


def test_stance_mean_target_keeps_the_com_lower_while_a_foot_is_below():
    mean = dataclasses.replace(PARAMS, mpc=dataclasses.replace(
        PARAMS.mpc, zmp_height_target="stance-mean"))
    plan = stairs_plan(riser=0.04)
    support = run_offline(plan, PARAMS)
    stance = run_offline(plan, mean)
    assert stance.failures == 0
    # single support on the upper step while the right foot is still on the floor
    swing = GaitGenerator(plan, PARAMS).schedule.swings[3]
    during = (support.t > swing.t_lift) & (support.t < 0.5 * (swing.t_lift + swing.t_land))
    lower = support.com[during, 2] - stance.com[during, 2]
    assert np.all(lower > 2e-3) and np.mean(lower) > 5e-3
    half_z = PARAMS.mpc.box_z / 2
    assert np.all(stance.zmp[during, 2] >= 0.04 - half_z - 1e-6)  # still inside the box
    assert stance.com[-1, 2] == pytest.approx(support.com[-1, 2], abs=2e-3)


def test_failed_qp_is_counted_and_the_shifted_solution_keeps_commands_finite():
    gen = GaitGenerator(flat_plan(n=4), PARAMS)
    for _ in range(30):
        gen.tick()
    before = gen.mpc.last_solution.copy()
    # kick the model state far outside what the box and stability constraint allow
    gen.mpc.state.values[1, 1] = 50.0  # [m/s] lateral CoM velocity
    ref = gen.tick()
    assert gen.mpc.stats.failures >= 1
    assert np.all(np.isfinite(ref.com)) and np.all(np.isfinite(ref.zmp))
    # the failed solve came one control period after the last good one, inside its first
    # 60 ms sample: the previous solution is used as it was
    failed_at = gen.time - gen.dt
    assert np.array_equal(gen.mpc.shifted_solution(failed_at), before)
    # one sampling interval after the good solve its first sample is past: dropped, and
    # the horizon's end is padded with zero
    later = gen.mpc.shifted_solution(failed_at - gen.dt + PARAMS.mpc.sampling)
    assert np.array_equal(later[:, :-1], before[:, 1:]) and not later[:, -1].any()
    for _ in range(200):
        ref = gen.tick()
        assert np.all(np.isfinite(ref.com))


def _tail_integral(u: np.ndarray, omega: float, durations: np.ndarray) -> float:
    """integral_0^T_h exp(-omega tau) zdot(tau) dtau for zdot piecewise constant on ``durations``."""
    total = 0.0
    start = 0.0
    for value, duration in zip(u, durations, strict=True):
        piece, _ = quad(lambda tau: math.exp(-omega * tau), start, start + duration,
                        epsabs=1e-14, epsrel=1e-12)
        total += value * piece
        start += duration
    return total


FIRST_INPUTS = ("sampling", "control-period")


def _with_first_input(first_input: str) -> GaitParams:
    return dataclasses.replace(PARAMS, mpc=dataclasses.replace(PARAMS.mpc,
                                                               first_input=first_input))


@pytest.mark.parametrize("first_input", FIRST_INPUTS)
def test_stability_constraint_holds_at_every_solution(first_input):
    """(4.22) and (4.23) against the integrals they stand for, not the QP's own rows.

    The divergent component x_u = c + cdot / omega must equal
    z + integral_0^inf exp(-omega tau) zdot(tau) dtau: for x and y with the
    horizon's inputs repeated periodically after it (4.22: the integral over
    one horizon divided by 1 - exp(-omega T_h)), for z with no input after it
    (4.23, about the CoM height above the ZMP).
    """
    params = _with_first_input(first_input)
    mpc_params = params.mpc
    plan = flat_plan(n=6, step=0.06)
    gen = GaitGenerator(plan, params)
    omega, delta, n = mpc_params.omega, mpc_params.sampling, mpc_params.horizon_steps
    durations = gen.mpc.input_durations
    assert durations.sum() == pytest.approx(n * delta)  # the same horizon T_h either way
    assert durations.size == (n + 1 if first_input == "control-period" else n)
    periodic = 1.0 / (1.0 - math.exp(-omega * n * delta))
    moving = 0
    for _ in range(150):
        t = gen.time
        centres = gen.schedule.zmp_centres(t + gen.mpc.box_offsets)
        state = gen.mpc.state.values.copy()
        u = gen.mpc.solve(t, centres)
        for axis in range(2):  # (4.22)
            c, cd, z = state[axis]
            tail = periodic * _tail_integral(u[axis], omega, durations)
            assert c + cd / omega - z == pytest.approx(tail, abs=1e-5)
            moving += bool(np.abs(u[axis]).max() > 1e-3)
        c, cd, z = state[2]  # (4.23)
        assert c + cd / omega - z - mpc_params.com_height == pytest.approx(
            _tail_integral(u[2], omega, durations), abs=1e-5)
        gen.mpc.integrate(u[:, 0])
        gen.tick_index += 1
    assert moving > 100  # the constraint was checked while the ZMP moved, not only at rest


def _lip_through_horizon(state: np.ndarray, inputs: np.ndarray, omega: float, gravity: float,
                         durations: np.ndarray) -> np.ndarray:
    """The variable-height LIP (4.13) integrated sample by sample under the horizon's inputs.

    ``state`` is (3 axes, [CoM, CoM velocity, ZMP]); ``inputs`` (3, N) the ZMP
    velocities, each held for its duration. x and y: cddot = omega^2 (c - z); z:
    cddot = omega^2 (c - z) - g. Integrated numerically (solve_ivp), not with
    the controller's discretisation or its prediction matrices.
    """
    out = np.array(state, dtype=float)
    for axis in range(3):
        g = gravity if axis == 2 else 0.0
        for u, duration in zip(inputs[axis], durations, strict=True):
            def rhs(_t, s, u=u, g=g):
                return [s[1], omega**2 * (s[0] - s[2]) - g, u]

            out[axis] = solve_ivp(rhs, (0.0, duration), out[axis], rtol=1e-12,
                                  atol=1e-13).y[:, -1]
    return out


@pytest.mark.parametrize("first_input", FIRST_INPUTS)
def test_the_planned_com_stays_bounded_when_the_lip_is_integrated_through_the_horizon(
        first_input):
    """Eq. 4.22 and 4.23 are what keep the CoM bounded. Checked on the pendulum itself.

    Write d = c + cdot / omega - z (and for z also minus g / omega^2). The LIP
    gives d' = omega d - zdot. So d stays bounded only for one value of d.
    Under (4.22), with the horizon's inputs repeated after it, the horizon ends
    with d as it began, so the walk can go on. Under (4.23), with no input after
    the horizon, the horizon ends with d = 0: the CoM is g / omega^2 above a
    ZMP that has stopped. The QP's inputs are run through a step-by-step
    integration of the pendulum from the state each solve started at. Any
    error in d at the start grows by exp(omega T_h) (about 600) over the
    horizon: the solver's inputs end within 2e-10 m of the bound, while 1 mm/s
    more on the first input shows as 3 cm (measured).
    """
    params = _with_first_input(first_input)
    mpc_params = params.mpc
    gen = GaitGenerator(flat_plan(n=6, step=0.06), params)
    omega, g = mpc_params.omega, mpc_params.gravity
    checked = moving = 0
    for tick in range(150):
        t = gen.time
        centres = gen.schedule.zmp_centres(t + gen.mpc.box_offsets)
        state = gen.mpc.state.values.copy()
        u = gen.mpc.solve(t, centres)
        if tick % 10 == 0:  # every 10th solve: solve_ivp sample by sample is slow
            end = _lip_through_horizon(state, u, omega, g, gen.mpc.input_durations)
            start_d = state[:, 0] + state[:, 1] / omega - state[:, 2]
            end_d = end[:, 0] + end[:, 1] / omega - end[:, 2]
            np.testing.assert_allclose(end_d[:2], start_d[:2], rtol=0, atol=1e-6)  # (4.22)
            assert end_d[2] - mpc_params.com_height == pytest.approx(0.0, abs=1e-6)  # (4.23)
            checked += 1
            moving += bool(np.abs(u[:2]).max() > 1e-3)
        gen.mpc.integrate(u[:, 0])
        gen.tick_index += 1
    assert checked == 15 and moving >= 10  # checked while the ZMP moved, not only at rest


def test_shrunk_box_follows_equation_4_19():
    p = MpcParams(box_x=0.05, box_z=0.05, com_height_min=0.2, com_offset_max=0.01)
    dx, _, dz = p.shrunk_box()
    assert dx == pytest.approx(0.05 * (1 - 0.05 / 0.4) - 0.05 / 0.2 * 0.01)
    assert dz == 0.05


def test_mpc_rejects_an_empty_box():
    from protocol.errors import ConfigError
    with pytest.raises(ConfigError, match="box"):
        VariableHeightMpc(MpcParams(box_x=0.01, box_z=0.1, com_height_min=0.05), 0.01,
                          np.zeros((3, 3)))


def test_a_first_input_of_one_control_period_keeps_short_double_supports_feasible():
    """The thesis' first input lasts delta (60 ms) and only its first 10 ms are applied.

    At the tick before a lift-off or a touch-down the ZMP must then stay in the
    support box for the next 10 ms and reach the box sliding away 60 ms later
    with one constant velocity: with 0.10 s double supports that is infeasible
    (measured: 55 failed QPs on this walk). Split at the control period, the
    first 10 ms and the rest of the first delta are two inputs, and every QP is
    feasible; the ZMP still never leaves its box.
    """
    timing = dataclasses.replace(PARAMS.timing, double_support=0.10)
    plan = flat_plan(n=10, step=0.08)
    thesis = run_offline(plan, dataclasses.replace(_with_first_input("sampling"), timing=timing))
    split_params = dataclasses.replace(_with_first_input("control-period"), timing=timing)
    split = run_offline(plan, split_params)
    assert thesis.failures > 10
    assert split.failures == 0
    centres = GaitGenerator(plan, split_params).schedule.zmp_centres(split.t)
    half = np.asarray(PARAMS.mpc.shrunk_box()) / 2
    assert np.all(np.abs(split.zmp - centres) <= half + 1e-6)


def test_the_shifted_solution_of_a_split_horizon_takes_the_input_running_at_each_start():
    gen = GaitGenerator(flat_plan(n=4), _with_first_input("control-period"))
    for _ in range(30):
        gen.tick()
    mpc = gen.mpc
    solved_at = gen.time - gen.dt
    before = mpc.last_solution.copy()
    assert np.array_equal(mpc.shifted_solution(solved_at), before)
    # 10 ms later the second input (running from 10 to 60 ms) covers both new first inputs
    later = mpc.shifted_solution(solved_at + gen.dt)
    np.testing.assert_array_equal(later[:, 0], before[:, 1])
    np.testing.assert_array_equal(later[:, 1], before[:, 1])
    np.testing.assert_array_equal(later[:, 2], before[:, 2])
    np.testing.assert_array_equal(later[:, -1], before[:, -1])
    # one delta later the new horizon's last input starts past the old one's end: zero
    after = mpc.shifted_solution(solved_at + PARAMS.mpc.sampling)
    np.testing.assert_array_equal(after[:, 2:-1], before[:, 3:])
    assert not after[:, -1].any()


def _rotated_flat_plan(yaw: float, n: int = 6, step: float = 0.08, width: float = 0.11):
    """flat_plan turned by ``yaw`` [rad] about the origin: the same walk, heading ``yaw``."""
    c, s = math.cos(yaw), math.sin(yaw)
    half = width / 2

    def pose(x: float, y: float) -> tuple[float, float, float, float]:
        return (c * x - s * y, s * x + c * y, 0.0, yaw)

    steps = [("left" if i % 2 == 0 else "right",
              pose(step * min(i + 1, n - 1), half if i % 2 == 0 else -half)) for i in range(n)]
    return plan_from_steps(pose(0.0, half), pose(0.0, -half), steps, apex=0.02)


@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.4, 1.5708])
def test_the_stance_box_lets_a_short_first_double_support_start_the_walk(yaw):
    """From rest, the CoM can only move towards the first support foot if the ZMP first
    goes the other way. The sliding box (thesis) does not leave it room for that in
    0.2 s: every QP fails from the first one (on a stance along the world's axes). In the box between the two feet, aligned
    with the stance whatever its heading, the walk starts, and the ZMP stays inside the
    two soles' support polygon (then in the support box)."""
    timing = dataclasses.replace(PARAMS.timing, first_double_support=0.2)
    plan = _rotated_flat_plan(yaw)
    split = _with_first_input("control-period")
    sliding = run_offline(plan, dataclasses.replace(split, timing=timing))
    stance_params = dataclasses.replace(split, timing=dataclasses.replace(
        timing, first_double_support_box="stance", stance_box_first_double_support=0.2))
    stance = run_offline(plan, stance_params)
    if yaw == 0.0:  # a diagonal stance leaves the world-aligned boxes more room
        assert sliding.failures > 100
    assert stance.failures == 0
    gen = GaitGenerator(plan, stance_params)
    half = np.asarray(PARAMS.mpc.shrunk_box()) / 2
    first = stance.t < 0.2 - 1e-9
    assert gen.schedule.first_double_support_end == pytest.approx(0.2)
    assert gen.schedule.frame_yaw == pytest.approx(yaw)
    lower, upper = gen.schedule.start_box
    in_frame = gen.mpc.frame_points(stance.zmp)
    assert np.all(in_frame[first, :2] >= lower - 1e-6)
    assert np.all(in_frame[first, :2] <= upper + 1e-6)
    # it used the room: the ZMP went towards the swing (left) foot before the right one
    across = in_frame[first, 1] - in_frame[0, 1]
    assert across.max() > 0.01
    later = ~first
    centres = gen.schedule.zmp_centres(stance.t[later])
    assert np.all(np.abs(in_frame[later, :2] - gen.mpc.frame_points(centres)[:, :2])
                  <= half[:2] + 1e-6)


def test_a_staggered_start_stance_has_no_box_between_its_feet_and_keeps_the_long_start():
    half = np.asarray(PARAMS.mpc.shrunk_box()) / 2
    lower, upper = start_stance_box(np.array([0.0, 0.055]), np.array([0.0, -0.055]), 0.0, half)
    np.testing.assert_allclose(lower, [-half[0], -0.055 - half[1]])
    np.testing.assert_allclose(upper, [half[0], 0.055 + half[1]])
    # 6 cm apart along the heading: the soles do not overlap along x
    assert start_stance_box(np.array([0.06, 0.055]), np.array([0.0, -0.055]), 0.0, half) is None
    staggered = plan_from_steps((0.06, 0.055, 0.0, 0.0), (0.0, -0.055, 0.0, 0.0),
                                [("right", (0.12, -0.055, 0.0, 0.0))], apex=0.02)
    params = dataclasses.replace(PARAMS, timing=dataclasses.replace(
        PARAMS.timing, first_double_support_box="stance"))
    schedule = GaitGenerator(staggered, params).schedule
    assert schedule.start_box is None
    assert schedule.first_double_support_end == pytest.approx(PARAMS.timing.first_double_support)
    assert schedule.swings[0].t_lift == pytest.approx(PARAMS.timing.first_double_support)
