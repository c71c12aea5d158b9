"""The on-board estimate over a 3 m closed-loop walk with stairs, against ground truth.

The simulated NAO (its own sensors: 12-bit encoders, noisy FSRs, a gyro 0.5
deg/s off about z, so that its inertial unit's yaw drifts ~20 deg over the
walk) walks bench/estimation.py's lane course: flat, three 3 cm steps up, two
down, 10 cm alternating steps, ~40 s. Every RobotState goes to the estimator;
ground truth is read only to score it, here.

Limits (issue 11): position drift <= 2 % of the distance, heading drift <= 2
deg, and a consistent covariance. Consistency: the 6-dof pose NEES (normalised
estimation error squared) of one sample of a consistent filter is chi-square
with 6 dof, so its time average lies in that law's 5-95 % range [1.64, 12.6]
(a filter that claims too much or too little certainty by a factor of ~2 in
standard deviation leaves it) and few samples lie beyond its 99 % quantile
(at most 5 %, 1 % expected; neighbouring samples are correlated). The
driver-side leg odometry (robot_sim.estimator) on the same run is the
baseline: the estimate must drift no more than it does.
"""

from __future__ import annotations

import pytest

from bench.estimation import CHI2_6_99, figures, lane_course, walk

DISTANCE = 3.0  # [m]
SEED = 3  # sensor errors of another robot than the ones the noise model was tuned on


@pytest.mark.slow
def test_the_estimate_drifts_less_than_two_percent_over_a_walk_with_stairs():
    log = walk(lane_course(DISTANCE), DISTANCE, seed=SEED, gyro_bias_z_dps=0.5)
    assert not log.fell and log.finished
    result = figures(log)
    assert result["distance_m"] > 0.95 * DISTANCE
    assert result["imu_yaw_drift_deg"] > 10.0  # the inertial unit's own yaw is useless here
    assert result["drift_percent"] <= 2.0
    assert result["yaw_drift_deg"] <= 2.0
    assert result["drift_percent"] <= result["legodometry_drift_percent"]
    assert 1.64 <= result["nees_mean"] <= 12.6
    assert result["nees_above_99_fraction"] <= 0.05, f"beyond chi2(6) {CHI2_6_99}"
    assert log.touchdowns >= 25  # every step landed as a new landmark
