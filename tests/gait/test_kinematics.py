"""The damped-least-squares kinematic controller on the shared NAO URDF."""

import numpy as np
import pinocchio as pin
import pytest

from runtime.kinematics.ik import DEFAULT_URDF, KinematicsParams, WholeBodyIk, urdf_joint_order

STAND = {"HipPitch": -0.35, "KneePitch": 0.70, "AnklePitch": -0.35}


def stand_posture(names):
    q = np.zeros(len(names))
    for i, name in enumerate(names):
        for joint, value in STAND.items():
            if name.endswith(joint) and name[0] in "LR":
                q[i] = value
    return q


@pytest.fixture
def ik():
    names, _ = urdf_joint_order(DEFAULT_URDF)
    return WholeBodyIk(KinematicsParams(), stand_posture(names), np.array([0.0, 0.0, 0.0, 0.0]))


def test_base_is_placed_on_the_stance(ik):
    left, right = ik.sole_pose("left"), ik.sole_pose("right")
    assert np.allclose(0.5 * (left[:3] + right[:3]), 0.0, atol=1e-9)
    assert left[1] > 0.04 and right[1] < -0.04
    assert abs(left[3]) < 1e-9 and abs(right[3]) < 1e-9


def test_tracks_com_and_a_lifted_rotated_foot(ik):
    com0 = ik.com()
    left0, right0 = ik.sole_pose("left"), ik.sole_pose("right")
    com_target = com0 + np.array([0.01, -0.03, -0.015])
    left_target = left0 + np.array([0.04, 0.0, 0.02, 0.15])
    for _ in range(100):  # 1 s at 100 Hz, within NAO's joint speeds
        ik.solve(com_target, left_target, right0, contacts=("right",))
    assert np.allclose(ik.com(), com_target, atol=1e-3)
    assert np.allclose(ik.sole_pose("left"), left_target, atol=1e-3)
    assert np.allclose(ik.sole_pose("right"), right0, atol=1e-4)
    # the two sole frames stay flat (zero roll and pitch)
    for side in ("left", "right"):
        rot = ik.data.oMf[ik.frame[side]].rotation
        assert rot[2, 2] == pytest.approx(1.0, abs=1e-4)


def test_hip_yaw_pitch_joints_are_one_motor(ik):
    names = ik.joint_names
    com = ik.com()
    left = ik.sole_pose("left") + np.array([0.0, 0.0, 0.01, 0.2])
    for _ in range(50):
        q = ik.solve(com, left, ik.sole_pose("right"))
        assert q[names.index("LHipYawPitch")] == q[names.index("RHipYawPitch")]
    assert abs(q[names.index("LHipYawPitch")]) > 0.05  # the yaw did use the shared joint


def test_unreachable_targets_respect_joint_and_speed_limits(ik):
    com = ik.com()
    far = ik.sole_pose("left") + np.array([0.5, 0.3, 0.4, 0.0])
    right = ik.sole_pose("right")
    previous = ik.joint_positions()
    for _ in range(60):
        q = ik.solve(com, far, right, contacts=("right",))
        assert np.all(np.isfinite(q))
        assert np.all(q >= ik.lower - 1e-9) and np.all(q <= ik.upper + 1e-9)
        assert np.all(np.abs(q - previous) <= ik.velocity_limit * ik.dt + 1e-9)
        previous = q
    # the support foot barely gives way (its weight is 100x the swing foot's)
    assert np.allclose(ik.sole_pose("right"), right, atol=1e-2)


def test_same_model_as_pinocchio_mimic_build():
    """The coupled joints are the URDF's mimic pair: pinocchio's mimic model agrees."""
    names, mimic = urdf_joint_order(DEFAULT_URDF)
    assert mimic == {"RHipYawPitch": "LHipYawPitch"}
    model = pin.buildModelFromUrdf(DEFAULT_URDF, mimic=True)
    assert model.nq == len(names) - 1


def _stretched_trailing_stance(ik):
    """CoM moved 6 cm ahead over the right foot, left foot 13 cm behind it: a flat left
    foot cannot be reached by NAO's 0.203 m leg (the trailing foot of a stair crossing)."""
    right = ik.sole_pose("right")
    left = ik.sole_pose("left") + np.array([-0.13, 0.0, 0.0, 0.0])
    com = np.array([right[0] + 0.01, right[1] + 0.01, ik.com()[2]])
    return com, left, right


def _toe(ik, side):
    placement = ik.data.oMf[ik.frame[side]]
    return placement.translation + placement.rotation @ np.array([0.075, 0.0, 0.0])


def test_a_toe_pivot_reaches_what_a_flat_foot_cannot(ik):
    from runtime.kinematics.ik import TOE_OFFSET
    names, _ = urdf_joint_order(DEFAULT_URDF)
    com, left, right = _stretched_trailing_stance(ik)
    flat = WholeBodyIk(KinematicsParams(), stand_posture(names), np.zeros(4))
    for _ in range(150):
        flat.solve(com, left, right, contacts=("right",))
        ik.solve(com, left, right, contacts=("right",), toe_pivot={"left": 0.0})
    wanted_toe = left[:3] + np.array([TOE_OFFSET, 0.0, 0.0])
    flat_miss = np.linalg.norm(flat.com() - com) + np.linalg.norm(_toe(flat, "left") - wanted_toe)
    pivot_miss = np.linalg.norm(ik.com() - com) + np.linalg.norm(_toe(ik, "left") - wanted_toe)
    assert flat_miss > 0.01  # the flat foot's leg is out of reach
    assert pivot_miss < 0.5 * flat_miss
    # the heel rose: the sole pitched toe-down, its toe stays on its target
    rotation = ik.data.oMf[ik.frame["left"]].rotation
    assert rotation[2, 0] < -0.1  # the sole x axis points down: heel up
    assert np.linalg.norm(_toe(ik, "left") - wanted_toe) < 0.01
    assert np.allclose(ik.sole_pose("right"), right, atol=1e-3)


def test_a_full_pitch_share_is_the_flat_foot(ik):
    names, _ = urdf_joint_order(DEFAULT_URDF)
    other = WholeBodyIk(KinematicsParams(), stand_posture(names), np.zeros(4))
    com = ik.com() + np.array([0.01, -0.02, -0.01])
    left = ik.sole_pose("left") + np.array([0.03, 0.0, 0.02, 0.1])
    right = ik.sole_pose("right")
    for _ in range(30):
        a = ik.solve(com, left, right, contacts=("right",), toe_pivot={"left": 1.0})
        b = other.solve(com, left, right, contacts=("right",))
    assert np.allclose(a, b, atol=1e-4)  # the same solution (its rows weigh the toe, not the centre)
