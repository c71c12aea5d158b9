"""Balance estimate (encoders + IMU + FSRs) and the stabiliser's feedback laws."""

import math

import numpy as np
import pytest

from robot_sim import model
from runtime.gait.balance import FSR_IN_SOLE, BalanceEstimator, BalanceParams
from runtime.gait.stabilizer import Stabilizer, StabilizerParams
from runtime.kinematics.ik import KinematicsParams, WholeBodyIk

DT = 0.01  # [s]


def _quaternion(roll: float = 0.0, pitch: float = 0.0, yaw: float = 0.0) -> np.ndarray:
    """(x, y, z, w) of ZYX Euler angles."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return np.array([sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy])


@pytest.fixture(scope="module")
def standing():
    """The IK at the stand posture on a stance at the origin, and its sole poses."""
    ik = WholeBodyIk(KinematicsParams(), model.STAND_POSTURE.copy(), np.zeros(4), DT)
    soles = {side: ik.sole_pose(side) for side in ("left", "right")}
    return ik, soles


def _estimator(ik: WholeBodyIk) -> BalanceEstimator:
    return BalanceEstimator(ik.model, ik.joint_q_index, ik.frame, DT, BalanceParams())


EVEN = {"left": np.full(4, 6.5), "right": np.full(4, 6.5)}  # [N] 52 N on both feet


def test_upright_estimate_is_the_kinematic_com(standing):
    ik, soles = standing
    est = _estimator(ik).update(ik.joint_positions(), _quaternion(), EVEN, soles)
    np.testing.assert_allclose(est.com, ik.com(), atol=1e-6)
    assert est.left_share == pytest.approx(0.5)


def test_the_inertial_units_heading_is_not_used(standing):
    """A drifted IMU yaw changes nothing: the heading comes from the anchor soles."""
    ik, soles = standing
    a = _estimator(ik).update(ik.joint_positions(), _quaternion(), EVEN, soles)
    b = _estimator(ik).update(ik.joint_positions(), _quaternion(yaw=0.5), EVEN, soles)
    np.testing.assert_allclose(a.com, b.com, atol=1e-9)


def test_a_torso_tilt_moves_the_com_estimate_with_it(standing):
    """Rolling 3 deg to the left about the left foot moves the CoM left by about h sin 3 deg."""
    ik, soles = standing
    load = {"left": np.full(4, 13.0), "right": np.zeros(4)}  # the left foot carries it all
    upright = _estimator(ik).update(ik.joint_positions(), _quaternion(), load, soles)
    tilted = _estimator(ik).update(ik.joint_positions(), _quaternion(roll=-math.radians(3)),
                                   load, soles)
    height = upright.com[2] - soles["left"][2]
    assert tilted.com[1] - upright.com[1] == pytest.approx(height * math.sin(math.radians(3)),
                                                           rel=0.15)


def test_measured_zmp_is_the_centre_of_the_fsr_forces(standing):
    ik, soles = standing
    only_front_left = {"left": np.array([10.0, 0.0, 0.0, 0.0]), "right": np.zeros(4)}
    est = _estimator(ik).update(ik.joint_positions(), _quaternion(), only_front_left, soles)
    expected = soles["left"][:2] + FSR_IN_SOLE["left"][0]
    np.testing.assert_allclose(est.zmp[:2], expected, atol=2e-3)


def test_com_velocity_follows_a_moving_estimate(standing):
    ik, soles = standing
    estimator = _estimator(ik)
    velocity = None
    for k in range(60):  # the stance slides 1 cm/s in x (as if the CoM moved over it)
        moved = {s: p + np.array([0.01 * k * DT, 0, 0, 0]) for s, p in soles.items()}
        velocity = estimator.update(ik.joint_positions(), _quaternion(), EVEN, moved).com_velocity
    assert velocity[0] == pytest.approx(0.01, rel=0.05)


def _estimate(standing, com_shift=(0.0, 0.0), velocity=(0.0, 0.0), forces=EVEN):
    ik, soles = standing
    est = _estimator(ik).update(ik.joint_positions(), _quaternion(), forces, soles)
    com = est.com + np.array([*com_shift, 0.0])
    return est.__class__(com=com, com_velocity=np.array([*velocity, 0.0]), zmp=est.zmp,
                         force=est.force, tilt=est.tilt)


def _reference(standing):
    ik, soles = standing
    return ik.com(), np.zeros(3), np.array([0.0, 0.0, 0.0]), soles["left"], soles["right"]


def test_disabled_stabiliser_is_open_loop(standing):
    stab = Stabilizer(StabilizerParams(enabled=False), 6.14, DT)
    com, vel, zmp, left, right = _reference(standing)
    out = stab.update(com, vel, zmp, left, right, 0, _estimate(standing, (0.02, 0.0)))
    assert not out.com_offset.any() and out.foot_height == {"left": 0.0, "right": 0.0}


def test_dcm_error_moves_the_com_command_against_it(standing):
    params = StabilizerParams(enabled=True, dcm_gain=1.0, dcm_integral_gain=0.0,
                              max_com_offset=0.03, force_admittance=0.0)
    stab = Stabilizer(params, 6.14, DT)
    com, vel, zmp, left, right = _reference(standing)
    out = stab.update(com, vel, zmp, left, right, 0, _estimate(standing, (0.01, -0.005)))
    np.testing.assert_allclose(out.com_offset[:2], [-0.01, 0.005], atol=1e-9)
    # a large error is saturated
    out = stab.update(com, vel, zmp, left, right, 0, _estimate(standing, (0.2, 0.0)))
    assert out.com_offset[0] == pytest.approx(-0.03)


def test_force_difference_lowers_the_underloaded_foot(standing):
    params = StabilizerParams(enabled=True, dcm_gain=0.0, dcm_integral_gain=0.0,
                              force_admittance=2e-4)
    stab = Stabilizer(params, 6.14, DT)
    com, vel, zmp, left, right = _reference(standing)
    heavy_right = {"left": np.full(4, 2.0), "right": np.full(4, 11.0)}
    est = _estimate(standing, forces=heavy_right)
    for _ in range(20):
        out = stab.update(com, vel, zmp, left, right, 0, est)
    assert out.foot_height["left"] < -1e-4 < 1e-4 < out.foot_height["right"]
    assert out.foot_height["right"] - out.foot_height["left"] <= params.force_height_limit
    # out of double support the difference decays, never jumps
    last = out.foot_height["left"]
    out = stab.update(com, vel, zmp, left, right, 1, est)
    assert last < out.foot_height["left"] < 0.0


def test_ankle_damping_opposes_the_body_rotation(standing):
    params = StabilizerParams(enabled=True, dcm_gain=0.0, dcm_integral_gain=0.0,
                              force_admittance=0.0, ankle_gyro_gain=0.05, gyro_cutoff=100.0)
    stab = Stabilizer(params, 6.14, DT)
    com, vel, zmp, left, right = _reference(standing)
    for _ in range(20):  # pitching forward (+y rate): the ankles press the toes down (+pitch)
        out = stab.update(com, vel, zmp, left, right, 0, _estimate(standing),
                          gyro=np.array([0.0, 0.4, 0.0]))
    assert out.ankle[1] == pytest.approx(0.05 * 0.4, rel=0.05)
    assert abs(out.ankle[0]) < 1e-9


def test_plan_heights_are_aligned_to_the_start_stance():
    """A map from depth puts the floor 2 mm high: the footsteps come down by the same."""
    from runtime.gait.plan import align_heights, plan_from_steps

    steps = [("left", (0.1, 0.055, 0.002, 0.0)), ("right", (0.2, -0.055, 0.0025, 0.0)),
             ("left", (0.3, 0.055, 0.022, 0.0)), ("right", (0.3, -0.055, 0.022, 0.0))]
    plan = plan_from_steps((0.0, 0.055, 0.0, 0.0), (0.0, -0.055, 0.0, 0.0), steps, apex=0.02)
    aligned = align_heights(plan, 0.005)
    heights = [float(step.pose[2]) for step in aligned.footsteps]
    assert heights == pytest.approx([-0.00025, 0.00025, 0.01975, 0.01975])
    # nothing level with the start: left alone
    up = plan_from_steps((0.0, 0.055, 0.0, 0.0), (0.0, -0.055, 0.0, 0.0),
                         [("left", (0.1, 0.055, 0.02, 0.0))], apex=0.02)
    assert align_heights(up, 0.005) is up


def test_heading_drift_of_a_standing_robot_is_its_slope():
    from runtime.gait.balance import HeadingDrift

    drift = HeadingDrift(window=5.0, minimum=1.5)
    rng = np.random.default_rng(3)
    for k in range(100):  # 1 s: too short to beat the prepare phase's own fit
        drift.add(k * DT, _quaternion(yaw=0.0023 * k * DT + rng.normal(0.0, 2e-4)))
    assert drift.rate() is None
    for k in range(100, 800):  # 8 s, of which the last 5 are kept
        drift.add(k * DT, _quaternion(roll=0.01, yaw=3.1 + 0.0023 * k * DT))  # wraps at pi
    assert drift.rate() == pytest.approx(0.0023, rel=0.01)
    drift.clear()
    assert drift.rate() is None


def test_a_long_stand_tells_the_heading_drift_better_than_a_short_one():
    """NAO's gyro noise (0.03 deg/s/sqrt(Hz), robot_sim.sensors) random-walks the heading;
    the whole of a 20 s stand fits the gyro's yaw bias better than its last 5 s (the slope of a random walk is
    uncertain as 1 / sqrt(T))."""
    from runtime.gait.balance import HeadingDrift

    deg = math.pi / 180.0
    bias = 0.2 * deg  # [rad/s]
    errors: dict[float, list[float]] = {5.0: [], 30.0: []}
    period = 0.05  # [s] readings at 20 Hz keep the test short; the noise is per sqrt(s)
    for seed in range(40):
        rng = np.random.default_rng(seed)
        yaw = np.cumsum(bias * period + rng.normal(0.0, 0.03 * deg * math.sqrt(period), 400))
        for window in errors:
            drift = HeadingDrift(window=window)
            for k, heading in enumerate(yaw):  # a 20 s stand
                drift.add(k * period, _quaternion(yaw=float(heading)))
            rate = drift.rate()
            assert rate is not None
            errors[window].append(abs(rate - bias))
    short, long = (float(np.sqrt(np.mean(np.square(errors[w])))) for w in (5.0, 30.0))
    assert long < 0.75 * short  # theory: sqrt(5 / 20) = 0.5; measured 0.64 over these seeds
    assert long < 0.012 * deg  # [rad/s]: under 0.36 deg of heading over a 30 s walk
    assert HeadingDrift().window >= 20.0  # the daemons' default keeps a whole stand
