"""NAO's joint transforms for the viewer agree with Rerun's own URDF joints."""

import warnings

import numpy as np
import pyarrow as pa
import pytest

from runtime.daemons.viz import ROBOT_URDF
from runtime.viz.robot_model import RobotModel, quaternion_multiply, rpy_quaternions


@pytest.fixture(scope="module")
def model() -> RobotModel:
    return RobotModel(ROBOT_URDF)


def _rerun_transform(model: RobotModel, name: str, value: float) -> tuple[np.ndarray, np.ndarray]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # out-of-limit warnings: limits are not what is tested
        transform = model.tree.get_joint_by_name(name).compute_transform(value, clamp=False)
    translation = pa.array(transform.translation.as_arrow_array()).to_pylist()[0]
    quaternion = pa.array(transform.quaternion.as_arrow_array()).to_pylist()[0]
    return np.asarray(translation), np.asarray(quaternion)


def test_every_movable_joint_moves_like_rerun_computes_it(model):
    assert len(model.joints.names) == 24  # NAO v5 legs, arms, head (RHipYawPitch mimics the left)
    rng = np.random.default_rng(7)
    values = rng.uniform(-1.2, 1.2, len(model.joints.names))
    translation, quaternion = model.joints.transforms(values)
    for i, name in enumerate(model.joints.names):
        want_t, want_q = _rerun_transform(model, name, float(values[i]))
        np.testing.assert_allclose(translation[i], want_t, atol=1e-6, err_msg=name)
        same = min(np.abs(quaternion[i] - want_q).max(), np.abs(quaternion[i] + want_q).max())
        assert same < 1e-6, (name, quaternion[i], want_q)


def test_a_state_without_the_mimicked_hip_moves_it_with_its_leader(model):
    left, right = "LHipYawPitch", "RHipYawPitch"
    values = model.joints.values([left], np.array([-0.4]))
    assert values[model.joints.names.index(right)] == pytest.approx(-0.4)
    named = model.joints.values([left, right], np.array([-0.4, 0.1]))
    assert named[model.joints.names.index(right)] == pytest.approx(0.1)


def test_rpy_follows_the_urdf_convention():
    roll, pitch, yaw = 0.3, -0.5, 1.1
    half = [np.array([np.sin(a / 2) * e for e in axis] + [np.cos(a / 2)])
            for a, axis in ((yaw, (0, 0, 1)), (pitch, (0, 1, 0)), (roll, (1, 0, 0)))]
    expected = quaternion_multiply(quaternion_multiply(half[0], half[1]), half[2])
    np.testing.assert_allclose(rpy_quaternions(np.array([roll, pitch, yaw])), expected, atol=1e-12)
