"""The pose history: look-ups at a capture stamp, interpolation, refusals."""

import math

import numpy as np
import pytest

from runtime.estimation.body_frames import BodyFrames, Placement, in_world, quaternion_matrix
from runtime.estimation.pose_buffer import ExtrapolationError, PoseBuffer


def _yaw_quat(yaw):
    return np.array([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])


def _filled(n=11, joints=24):
    buffer = PoseBuffer(span_s=2.0)
    for k in range(n):
        t = 0.01 * k
        cov = np.eye(6) * (1e-6 * (1 + k))
        buffer.add_pose(t, [0.1 * k, 0.0, 0.3], _yaw_quat(0.01 * k), cov)
        buffer.add_joints(t, np.full(joints, 0.001 * k))
    return buffer


def test_lookup_at_a_tick_is_that_sample_and_between_ticks_interpolates():
    buffer = _filled()
    at = buffer.lookup(0.05)
    assert at.position == pytest.approx([0.5, 0.0, 0.3])
    assert at.covariance[0, 0] == pytest.approx(6e-6)
    mid = buffer.lookup(0.055)
    assert mid.position[0] == pytest.approx(0.55)
    yaw = 2 * math.atan2(mid.quaternion[2], mid.quaternion[3])
    assert yaw == pytest.approx(0.055, abs=1e-9)
    assert mid.joints[0] == pytest.approx(0.0055)


def test_stamps_outside_the_history_are_refused_with_the_span():
    buffer = _filled()
    with pytest.raises(ExtrapolationError) as newer:
        buffer.lookup(0.2)
    assert newer.value.too_new and newer.value.newest_s == pytest.approx(0.1)
    with pytest.raises(ExtrapolationError) as older:
        buffer.lookup(-0.01)
    assert not older.value.too_new
    with pytest.raises(ExtrapolationError):
        PoseBuffer().lookup(0.0)


def test_old_samples_fall_out_and_out_of_order_or_nan_samples_are_not_kept():
    buffer = PoseBuffer(span_s=0.05)
    for k in range(20):
        buffer.add_pose(0.01 * k, [k, 0, 0], _yaw_quat(0), np.eye(6))
        buffer.add_joints(0.01 * k, np.zeros(3))
    with pytest.raises(ExtrapolationError):
        buffer.lookup(0.1)  # older than the 0.05 s kept
    assert not buffer.add_pose(0.12, [0, 0, 0], _yaw_quat(0), np.eye(6))
    assert not buffer.add_pose(0.3, [math.nan, 0, 0], _yaw_quat(0), np.eye(6))
    assert buffer.lookup(0.19).position[0] == pytest.approx(19)


def test_camera_pose_matches_the_simulators_kinematics():
    from robot_sim import model
    from robot_sim.estimator import Kinematics

    q = model.STAND_POSTURE.copy()
    q[model.JOINT_NAMES.index("HeadPitch")] = 0.4
    body = BodyFrames()
    assert list(body.joint_names) == list(model.JOINT_NAMES)
    ours = body.torso_frames(q)["camera"]
    theirs = Kinematics().frames(q)[model.CAMERA_LINK]
    assert ours.position == pytest.approx(np.array(theirs.translation), abs=1e-9)
    assert ours.rotation == pytest.approx(np.array(theirs.rotation), abs=1e-9)
    torso = Placement(np.array([1.0, 2.0, 0.3]), quaternion_matrix(_yaw_quat(math.pi / 2)))
    world = in_world(torso, ours)
    # turned 90 deg: the camera's forward offset from the torso points along +y
    assert world.position[1] - 2.0 == pytest.approx(ours.position[0], abs=1e-9)
