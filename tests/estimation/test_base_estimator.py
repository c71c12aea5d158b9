"""The on-board base estimator on synthetic sensor streams (no simulator: fast).

A NAO standing in its stand posture: encoders at the posture, the gyro reading
only its bias, the accelerometer gravity, the FSRs its weight. What a user of
the estimate notices: the robot that does not move is not seen to move (nor
turn, whatever the gyro's bias), a robot lifted off the ground is known to be
known less well, and a bad reading is refused without touching the estimate.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from robot_sim import model
from runtime.estimation import BaseEstimator, EstimatorInputError, EstimatorParams, LegKinematics
from runtime.gait.balance import yaw_of
from runtime.gait.controller import simulated_nao_params
from runtime.kinematics.ik import WholeBodyIk

DT = 0.01  # [s]
WEIGHT_FSR = np.full(4, 6.6)  # [N] 5.3 kg over 8 FSRs


def _estimator(start: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0),
               params: EstimatorParams | None = None) -> tuple[BaseEstimator, WholeBodyIk]:
    ik = WholeBodyIk(simulated_nao_params().kinematics, model.STAND_POSTURE,
                     np.array(start), DT)
    estimator = BaseEstimator(LegKinematics(ik.model, ik.joint_q_index), params)
    yaw = start[3]
    level = np.array([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])
    estimator.start(model.STAND_POSTURE, level, ik.sole_pose("left"), ik.sole_pose("right"),
                    WEIGHT_FSR, WEIGHT_FSR)
    return estimator, ik


def _stand(estimator: BaseEstimator, seconds: float, gyro_bias: np.ndarray,
           fsr: np.ndarray = WEIGHT_FSR, yaw0: float = 0.0) -> None:
    imu_yaw = yaw0
    for _ in range(round(seconds / DT)):
        imu_yaw += float(gyro_bias[2]) * DT  # the inertial unit integrates the bias
        quat = np.array([0.0, 0.0, math.sin(imu_yaw / 2), math.cos(imu_yaw / 2)])
        estimator.update(model.STAND_POSTURE, quat, gyro_bias, np.array([0.0, 0.0, 9.81]),
                         fsr, fsr, DT)


def test_a_standing_robot_stays_put_and_learns_the_gyro_bias():
    """20 s standing with a gyro 0.8 deg/s off about z (4 sigma of the prior): the inertial
    unit's own yaw walks 16 deg away; the estimate's heading stays within 0.05 deg and its
    position within 1 mm, and the bias is learnt to within 0.05 deg/s."""
    estimator, ik = _estimator()
    start = estimator.estimate()
    bias = np.radians([0.1, -0.1, 0.8])  # [rad/s]
    _stand(estimator, 20.0, bias)
    end = estimator.estimate()
    assert np.linalg.norm(end.position - start.position) < 1e-3
    assert abs(math.degrees(end.yaw - start.yaw)) < 0.05
    assert np.degrees(np.abs(end.gyro_bias - bias)).max() < 0.05
    assert end.contacts == ("left", "right")
    assert np.linalg.norm(estimator.foot_pose("left") - ik.sole_pose("left")) < 1e-3


def test_the_estimate_starts_on_the_given_stance_and_heading():
    """Started on a stance at (1, 2, 0.1) facing 90 deg: the torso is above the soles'
    midpoint (NAO's torso origin ~0.3 m above its soles in the stand posture), facing
    90 deg, and the pose covariance is a valid one (symmetric, positive definite)."""
    estimator, ik = _estimator((1.0, 2.0, 0.1, math.pi / 2))
    pose = estimator.estimate()
    mid = 0.5 * (ik.sole_pose("left")[:3] + ik.sole_pose("right")[:3])
    assert np.linalg.norm(pose.position[:2] - mid[:2]) < 0.03
    assert 0.25 < pose.position[2] - mid[2] < 0.40
    assert abs(math.degrees(math.remainder(pose.yaw - math.pi / 2, 2 * math.pi))) < 0.1
    assert np.allclose(pose.covariance, pose.covariance.T)
    assert np.linalg.eigvalsh(pose.covariance).min() > 0.0


def test_a_lifted_robot_is_known_less_well():
    """With no foot loaded (held in the air) for 2 s only the IMU carries the estimate: its
    position standard deviation grows well beyond the standing robot's."""
    standing, _ = _estimator()
    lifted, _ = _estimator()
    _stand(standing, 2.0, np.zeros(3))
    _stand(lifted, 2.0, np.zeros(3), fsr=np.zeros(4))
    sigma_standing = np.sqrt(np.diag(standing.estimate().covariance)[:3])
    sigma_lifted = np.sqrt(np.diag(lifted.estimate().covariance)[:3])
    assert lifted.estimate().contacts == ()
    assert np.all(sigma_lifted > 3.0 * sigma_standing)


@pytest.mark.parametrize(("name", "value"), [
    ("gyro", np.array([0.0, np.nan, 0.0])),
    ("accelerometer", np.array([0.0, 0.0])),
    ("fsr_left", np.array([1.0, 2.0, np.inf, 0.0])),
    ("joints", np.zeros(3)),
    ("dt", 0.0),
])
def test_a_bad_reading_is_refused_and_changes_nothing(name, value):
    estimator, _ = _estimator()
    _stand(estimator, 0.1, np.zeros(3))
    before = estimator.estimate()
    covariance = estimator.P.copy()
    reading = {"joints": model.STAND_POSTURE, "imu_quaternion": np.array([0.0, 0.0, 0.0, 1.0]),
               "gyro": np.zeros(3), "accelerometer": np.array([0.0, 0.0, 9.81]),
               "fsr_left": WEIGHT_FSR, "fsr_right": WEIGHT_FSR, "dt": DT, name: value}
    with pytest.raises(EstimatorInputError) as info:
        estimator.update(**reading)
    assert info.value.field == name
    after = estimator.estimate()
    assert np.array_equal(after.position, before.position)
    assert np.array_equal(estimator.P, covariance)


def test_a_short_bounce_keeps_the_feet_and_a_lift_lets_one_go():
    """A foot unloaded for one 10 ms sample (the load flipping between the feet) is still a
    landmark; unloaded for 0.1 s it has lifted; loaded again, it lands anew."""
    estimator, _ = _estimator()
    zero = np.zeros(4)
    heavy = 2.0 * WEIGHT_FSR
    level = np.array([0.0, 0.0, 0.0, 1.0])
    g = np.array([0.0, 0.0, 9.81])
    estimator.update(model.STAND_POSTURE, level, np.zeros(3), g, zero, heavy, DT)
    assert estimator.estimate().contacts == ("left", "right")
    for _ in range(10):
        estimator.update(model.STAND_POSTURE, level, np.zeros(3), g, zero, heavy, DT)
    assert estimator.estimate().contacts == ("right",)
    estimator.update(model.STAND_POSTURE, level, np.zeros(3), g, WEIGHT_FSR, WEIGHT_FSR, DT)
    assert estimator.estimate().contacts == ("left", "right")
    assert estimator.stats.touchdowns == 1
    assert yaw_of(estimator.estimate().rotation) == pytest.approx(0.0, abs=1e-3)


def _reading(accelerometer: np.ndarray, fsr_left: np.ndarray, fsr_right: np.ndarray,
             dt: float) -> dict:
    return {"joints": model.STAND_POSTURE, "imu_quaternion": np.array([0.0, 0.0, 0.0, 1.0]),
            "gyro": np.zeros(3), "accelerometer": accelerometer, "fsr_left": fsr_left,
            "fsr_right": fsr_right, "dt": dt}


def test_an_update_spanning_seconds_reseats_on_the_standing_foot_instead_of_integrating():
    """After a 2.5 s stall of its caller, one update carries a sample taken as the torso
    rocked (1 m/s^2 forward): integrated over the gap it would move the torso 3 m. It is
    re-seated on the foot that stood through it instead: within 5 mm of where it was, at
    rest, the reason on the estimate and counted; the filter then goes on as before."""
    estimator, _ = _estimator()
    _stand(estimator, 0.5, np.zeros(3))
    before = estimator.estimate()
    rocking = np.array([1.0, 0.0, 9.81])  # [m/s^2]
    after = estimator.update(**_reading(rocking, WEIGHT_FSR, WEIGHT_FSR, 2.5))
    assert np.linalg.norm(after.position - before.position) < 5e-3
    assert abs(math.degrees(after.yaw - before.yaw)) < 0.05
    assert np.linalg.norm(after.velocity) == 0.0
    assert "2.500 s" in after.reseated and "left foot" in after.reseated
    assert estimator.stats.gaps == 1 and estimator.stats.longest_gap_s == 2.5
    assert after.contacts == ("left", "right")
    assert np.linalg.eigvalsh(after.covariance).min() > 0.0
    _stand(estimator, 1.0, np.zeros(3))
    settled = estimator.estimate()
    assert np.linalg.norm(settled.position - before.position) < 5e-3
    assert settled.reseated == ""


def test_without_the_guard_the_same_update_throws_the_pose_metres_off():
    """The same gap with the limit above it (what the filter did before): metres."""
    estimator, _ = _estimator(params=EstimatorParams(max_update_dt_s=10.0))
    _stand(estimator, 0.5, np.zeros(3))
    before = estimator.estimate()
    after = estimator.update(**_reading(np.array([1.0, 0.0, 9.81]), WEIGHT_FSR, WEIGHT_FSR, 2.5))
    assert np.linalg.norm(after.position - before.position) > 1.0
    assert estimator.stats.gaps == 0


def test_a_foot_that_came_down_during_the_gap_lands_where_the_legs_put_it():
    """The right foot was in the air when the caller stalled (the robot's driver put it
    down meanwhile): the base comes from the left, the right is a new landmark."""
    estimator, ik = _estimator()
    zero = np.zeros(4)
    for _ in range(10):  # 0.1 s with the right foot unloaded: lifted
        estimator.update(**_reading(np.array([0.0, 0.0, 9.81]), 2.0 * WEIGHT_FSR, zero, DT))
    assert estimator.estimate().contacts == ("left",)
    after = estimator.update(**_reading(np.array([0.0, 0.0, 9.81]), WEIGHT_FSR, WEIGHT_FSR,
                                        1.0))
    assert "left foot" in after.reseated and after.contacts == ("left", "right")
    assert np.linalg.norm(estimator.foot_pose("right")[:3] - ik.sole_pose("right")[:3]) < 3e-3


def test_a_gap_with_no_foot_to_stand_on_is_refused_and_changes_nothing():
    """Both feet unloaded after the gap (the robot held up, or fallen): nothing to re-seat
    on; refused with the span and the reason, counted, the filter untouched."""
    from runtime.estimation.invariant_ekf import EstimatorGapError

    estimator, _ = _estimator()
    _stand(estimator, 0.2, np.zeros(3))
    before = estimator.estimate()
    covariance = estimator.P.copy()
    zero = np.zeros(4)
    with pytest.raises(EstimatorGapError) as info:
        estimator.update(**_reading(np.array([0.0, 0.0, 9.81]), zero, zero, 3.0))
    assert isinstance(info.value, EstimatorInputError) and info.value.field == "dt"
    assert info.value.gap_s == 3.0 and "no foot is loaded" in str(info.value)
    assert np.array_equal(estimator.estimate().position, before.position)
    assert np.array_equal(estimator.P, covariance)
    assert estimator.stats.gaps_refused == 1 and estimator.stats.gaps == 0


def test_skipped_states_under_the_limit_are_still_integrated():
    """A few states skipped (0.15 s, below max_update_dt_s) are one ordinary update."""
    estimator, _ = _estimator()
    _stand(estimator, 0.2, np.zeros(3))
    after = estimator.update(**_reading(np.array([0.0, 0.0, 9.81]), WEIGHT_FSR, WEIGHT_FSR,
                                        0.15))
    assert after.reseated == "" and estimator.stats.gaps == 0
