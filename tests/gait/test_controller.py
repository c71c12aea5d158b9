"""Walking controller (MPC + swing + IK) without the simulator."""

import numpy as np
import pinocchio as pin

from runtime.gait.controller import WalkingController, simulated_nao_params
from runtime.kinematics.ik import DEFAULT_URDF, urdf_joint_order
from tests.gait.conftest import stairs_plan
from tests.gait.test_kinematics import stand_posture

IMU_LEVEL = np.array([0.0, 0.0, 0.0, 1.0])


def controller():
    names, _ = urdf_joint_order(DEFAULT_URDF)
    return WalkingController(stairs_plan(riser=0.03), simulated_nao_params(),
                             stand_posture(names))


def _imu_of(ctrl: WalkingController) -> np.ndarray:
    """What a perfect inertial unit reads on the commanded configuration (x, y, z, w)."""
    rotation = ctrl.ik.data.oMf[ctrl.ik.torso_frame].rotation
    return np.array(pin.Quaternion(rotation).coeffs())


def test_feedback_is_neutral_when_the_robot_follows_exactly():
    open_loop, closed = controller(), controller()
    measured = closed.ik.joint_positions()
    imu = _imu_of(closed)
    while not open_loop.finished:
        a = open_loop.tick()
        b = closed.tick(measured, imu)
        measured = b.joint_targets
        imu = _imu_of(closed)
        # what differs is the IK's residual at touch-down (a foot lands ~0.05 mm from
        # its target, and that is where the estimate then holds it)
        assert np.allclose(a.left_target[:3], b.left_target[:3], atol=2e-4)
        assert np.allclose(a.right_target[:3], b.right_target[:3], atol=2e-4)
        assert np.allclose(a.com_target, b.com_target, atol=1e-9)
        # (the joints themselves may differ by centiradians mid-swing: the IK's tracking
        # of a fast swing up the riser is path-dependent; both end on the plan below)
    # and the commanded feet end exactly on the plan
    left, right = open_loop.plan.final_poses()
    for ctrl in (open_loop, closed):
        assert np.allclose(ctrl.ik.sole_pose("left"), left, atol=1e-4)
        assert np.allclose(ctrl.ik.sole_pose("right"), right, atol=1e-4)
    assert open_loop.generator.mpc.stats.failures == 0


def test_landed_foot_is_re_anchored_from_the_encoders_without_a_jump():
    ctrl = controller()
    measured = ctrl.ik.joint_positions()
    swing = ctrl.generator.schedule.swings[0]
    while ctrl.walk_time < swing.t_land - 0.015:  # stop one tick before touch-down
        measured = ctrl.tick(measured, IMU_LEVEL).joint_targets
    # the robot's left foot came down short (its hip pitch lags)
    short = measured.copy()
    names = ctrl.ik.joint_names
    short[names.index("LHipPitch")] += 0.03
    out = ctrl.tick(short, IMU_LEVEL)
    # at touch-down the foot is held where its swing ended (no jump: at most the 1 mm
    # per period of the re-anchoring), at the plan's height
    assert np.linalg.norm(out.left_target[:2] - swing.end[:2]) <= 1e-3 + 1e-9
    assert out.left_target[2] == swing.end[2]
    measured_pose = ctrl.ik.relative_sole_poses(short)
    right = ctrl.feet.estimates()[1]
    expected = right[:2] + measured_pose["left"][0][:2] - measured_pose["right"][0][:2]
    assert np.linalg.norm(expected - swing.end[:2]) > 3e-3  # it really landed short
    previous = out.left_target
    for _ in range(15):  # the re-anchoring moves the target at most 1 mm per period
        out = ctrl.tick(short, IMU_LEVEL)
        assert np.linalg.norm(out.left_target[:2] - previous[:2]) <= 1e-3 + 1e-9
        assert out.left_target[2] == swing.end[2]
        previous = out.left_target
    assert np.allclose(out.left_target[:2], expected, atol=1e-6)


def test_bad_sensor_values_are_skipped_and_never_give_nan_commands():
    ctrl = controller()
    measured = ctrl.ik.joint_positions()
    while not ctrl.finished:  # encoders dead for the whole walk, IMU garbage at times
        imu = np.array([np.nan, 0, 0, 1.0]) if ctrl.ticks % 3 else np.zeros(4)
        out = ctrl.tick(np.full_like(measured, np.nan), imu)
        assert np.all(np.isfinite(out.joint_targets))
    left, right = ctrl.plan.final_poses()
    assert np.allclose(ctrl.ik.sole_pose("left"), left, atol=1e-4)
    assert np.allclose(ctrl.ik.sole_pose("right"), right, atol=1e-4)


def test_stop_after_lands_the_swing_under_way_and_settles():
    ctrl = controller()
    measured = ctrl.ik.joint_positions()
    second = ctrl.generator.schedule.swings[1]
    while ctrl.walk_time < 0.5 * (second.t_lift + second.t_land):
        measured = ctrl.tick(measured, IMU_LEVEL).joint_targets
    assert ctrl.current_step() == 1
    assert ctrl.stop_after(ctrl.current_step()) == 2
    while not ctrl.finished:
        measured = ctrl.tick(measured, IMU_LEVEL).joint_targets
    left, right = ctrl.foot_estimates()
    assert np.allclose(left, ctrl.plan.footsteps[0].pose, atol=1e-3)
    assert np.allclose(right, second.end, atol=1e-3)  # the swing in the air landed
    mid = 0.5 * (left[:3] + right[:3])
    assert np.allclose(ctrl.generator.mpc.state.com[:2], mid[:2], atol=5e-3)


def test_a_robot_already_at_walking_height_starts_at_once():
    """After a plan (the CoM at the MPC's start height) the next one skips the prepare phase;
    from the upright standing posture, or with no heading drift measured, it is kept."""
    names, _ = urdf_joint_order(DEFAULT_URDF)
    params = simulated_nao_params()
    first = WalkingController(stairs_plan(riser=0.03), params, stand_posture(names),
                              heading_rate=0.0)
    while not first.finished:
        walked = first.tick()
    assert first.walk_time > 0.0
    upright = first._prepare_ticks  # the CoM lowers from the standing posture
    assert upright * first.dt >= 0.2
    crouched = walked.joint_targets  # where the first plan left the robot: at walking height
    plan = stairs_plan(riser=0.0)
    again = WalkingController(plan, params, crouched, heading_rate=0.0)
    assert again._prepare_ticks * again.dt <= 0.1 < upright * first.dt
    unknown = WalkingController(plan, params, crouched)  # the drift is fitted over the phase
    assert unknown._prepare_ticks * unknown.dt == params.prepare_time
    ticks = 0
    while again.tick().reference is None:
        ticks += 1
    assert ticks == again._prepare_ticks


def test_a_splice_outside_the_plan_is_refused_and_changes_nothing():
    import pytest
    ctrl = controller()
    before = ctrl.plan
    for keep in (-1, len(before.footsteps) + 1):
        with pytest.raises(ValueError, match="keep must be in"):
            ctrl.splice(keep, before.footsteps)
    assert ctrl.plan is before
    ctrl.splice(len(before.footsteps), ())  # joining at the end with nothing: the same walk
    assert ctrl.plan.footsteps == before.footsteps
