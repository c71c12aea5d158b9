"""The NAO URDF agrees between pybullet and pinocchio (mass, CoM, sole poses)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pybullet as pb
import pytest

from robot_sim.model import (
    JOINT_LOWER,
    JOINT_NAMES,
    JOINT_UPPER,
    MIMIC_JOINTS,
    SOLE_LINKS,
    STAND_POSTURE,
    TOTAL_MASS,
    URDF_PATH,
    apply_mimic,
    urdf_gen,
)


@pytest.fixture(scope="module")
def bullet():
    client = pb.connect(pb.DIRECT)
    body = pb.loadURDF(str(URDF_PATH), physicsClientId=client)
    yield client, body
    pb.disconnect(client)


def _bullet_joints(client, body):
    infos = [pb.getJointInfo(body, i, physicsClientId=client)
             for i in range(pb.getNumJoints(body, physicsClientId=client))]
    return {info[12].decode(): info[0] for info in infos}, infos


def _bullet_state(client, body, base_pos, base_quat, q):
    """Set a pose; return (mass, com, {side: (pos, rot)}) from pybullet."""
    links, infos = _bullet_joints(client, body)
    # pybullet places the base by its inertial frame: convert from the link frame
    dyn = pb.getDynamicsInfo(body, -1, physicsClientId=client)
    com_pos, com_quat = pb.multiplyTransforms(base_pos, base_quat, dyn[3], dyn[4])
    pb.resetBasePositionAndOrientation(body, com_pos, com_quat, physicsClientId=client)
    index = {info[1].decode(): info[0] for info in infos}
    for name, value in zip(JOINT_NAMES, q, strict=True):
        pb.resetJointState(body, index[name], value, physicsClientId=client)
    masses, coms = [], []
    for link in range(-1, len(infos)):
        mass = pb.getDynamicsInfo(body, link, physicsClientId=client)[0]
        if link == -1:
            pos = pb.getBasePositionAndOrientation(body, physicsClientId=client)[0]
        else:
            pos = pb.getLinkState(body, link, computeForwardKinematics=True,
                                  physicsClientId=client)[0]
        masses.append(mass)
        coms.append(pos)
    m = np.array(masses)
    com = (m[:, None] * np.array(coms)).sum(axis=0) / m.sum()
    soles = {}
    for side, name in SOLE_LINKS.items():
        state = pb.getLinkState(body, links[name], computeForwardKinematics=True,
                                physicsClientId=client)
        rot = np.array(pb.getMatrixFromQuaternion(state[5])).reshape(3, 3)
        soles[side] = (np.array(state[4]), rot)
    return float(m.sum()), com, soles


def _pin_state(model, base_pos, base_quat, q):
    data = model.createData()
    full = np.zeros(model.nq)
    full[:3] = base_pos
    full[3:7] = base_quat  # x, y, z, w as pybullet
    for name, value in zip(JOINT_NAMES, q, strict=True):
        jid = model.getJointId(name)
        if name in MIMIC_JOINTS and model.joints[jid].idx_q < 0:
            continue
        idx = model.joints[jid].idx_q
        if idx >= 0 and model.joints[jid].nq == 1:
            full[idx] = value
    com = pin.centerOfMass(model, data, full)
    pin.updateFramePlacements(model, data)
    soles = {}
    for side, name in SOLE_LINKS.items():
        frame = data.oMf[model.getFrameId(name)]
        soles[side] = (np.array(frame.translation), np.array(frame.rotation))
    return float(pin.computeTotalMass(model)), np.array(com), soles


@pytest.mark.parametrize("mimic", [False, True])
def test_pybullet_and_pinocchio_agree(bullet, mimic):
    client, body = bullet
    model = pin.buildModelFromUrdf(str(URDF_PATH), pin.JointModelFreeFlyer(), mimic=mimic)
    rng = np.random.default_rng(7)
    for _ in range(10):
        q = apply_mimic(rng.uniform(JOINT_LOWER, JOINT_UPPER))
        base_pos = rng.uniform(-1.0, 1.0, 3)
        base_quat = rng.normal(size=4)
        base_quat /= np.linalg.norm(base_quat)
        m_b, com_b, soles_b = _bullet_state(client, body, base_pos, base_quat, q)
        m_p, com_p, soles_p = _pin_state(model, base_pos, base_quat, q)
        assert m_b == pytest.approx(m_p, abs=1e-6)
        np.testing.assert_allclose(com_b, com_p, atol=1e-6)
        for side in SOLE_LINKS:
            np.testing.assert_allclose(soles_b[side][0], soles_p[side][0], atol=1e-6)
            np.testing.assert_allclose(soles_b[side][1], soles_p[side][1], atol=1e-6)


def test_model_numbers(bullet):
    client, body = bullet
    links, infos = _bullet_joints(client, body)
    revolute = [info[1].decode() for info in infos if info[2] == pb.JOINT_REVOLUTE]
    assert tuple(revolute) == JOINT_NAMES  # pybullet numbers joints in JOINT_NAMES order
    model = pin.buildModelFromUrdf(str(URDF_PATH))
    assert tuple(model.names)[1:] == JOINT_NAMES  # and so does pinocchio
    assert model.nq == len(JOINT_NAMES)
    assert pin.buildModelFromUrdf(str(URDF_PATH), mimic=True).nq == len(JOINT_NAMES) - 1
    assert TOTAL_MASS == pytest.approx(5.305, abs=0.001)  # reference A4
    for name in ("l_sole", "r_sole", "imu", "xtion", "xtion_optical"):
        assert name in links
    # the 45-degree HipYawPitch axes, mirrored
    axes = {info[1].decode(): np.array(info[13]) for info in infos}
    np.testing.assert_allclose(axes["LHipYawPitch"], [0, 0.7071068, -0.7071068], atol=1e-6)
    np.testing.assert_allclose(axes["RHipYawPitch"], [0, 0.7071068, 0.7071068], atol=1e-6)


def test_zero_pose_geometry(bullet):
    """Straight legs: torso 333.09 mm above the soles, soles 100 +/- 6 mm apart."""
    client, body = bullet
    q = np.zeros(len(JOINT_NAMES))
    _, com, soles = _bullet_state(client, body, np.zeros(3), np.array([0, 0, 0, 1.0]), q)
    left, right = soles["left"][0], soles["right"][0]
    assert left[2] == pytest.approx(-0.33309, abs=1e-6)
    assert right[2] == pytest.approx(-0.33309, abs=1e-6)
    assert left[1] - right[1] == pytest.approx(0.100 + 2 * urdf_gen.SOLE_OFFSET_Y, abs=1e-6)
    assert left[0] == pytest.approx(urdf_gen.SOLE_OFFSET_X, abs=1e-6)
    # reference A4: whole-body CoM at zero pose 0.297 m above the sole
    assert com[2] - left[2] == pytest.approx(0.297, abs=0.002)


def test_stand_posture_soles_flat(bullet):
    client, body = bullet
    _, com, soles = _bullet_state(client, body, np.zeros(3), np.array([0, 0, 0, 1.0]),
                                  STAND_POSTURE)
    for side in SOLE_LINKS:
        np.testing.assert_allclose(soles[side][1], np.eye(3), atol=1e-9)
    # the CoM is over the support polygon (between the soles, inside the foot length)
    assert abs(com[0] - soles["left"][0][0]) < 0.03
    assert abs(com[1]) < 0.01


def test_committed_urdf_is_the_generators_output():
    """config/robots/nao_v5.urdf is regenerated, not hand-edited."""
    assert URDF_PATH.read_text() == urdf_gen.urdf_text()
