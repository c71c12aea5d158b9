"""The robot's own feet and legs are not terrain: they never reach the map."""

import math

import numpy as np

from runtime.mapping.projection import MeasuredPoints
from runtime.mapping.self_filter import FootBox, without_robot


def test_points_on_a_foot_and_its_shin_are_dropped_the_floor_beside_it_kept():
    foot = FootBox(x=0.3, y=0.05, z=0.0, yaw=math.pi / 2)  # turned: long along y
    xyz = np.array([
        [0.3, 0.05, 0.03],    # the foot's top
        [0.3, 0.14, 0.20],    # the shin, 9 cm along the (turned) sole
        [0.3, 0.05, 0.002],   # the floor at the sole's edge: kept
        [0.45, 0.05, 0.03],   # 15 cm across the turned sole: a step beside it, kept
        [0.3, 0.25, 0.03],    # past the box's length: kept
    ])
    assert without_robot(MeasuredPoints(xyz.copy(), np.full(5, 1e-6)), [])[1] == 0
    kept, dropped = without_robot(MeasuredPoints(xyz.copy(), np.arange(5.0)), [foot])
    assert dropped == 2
    assert kept.xyz.tolist() == xyz[2:].tolist()
    assert kept.variance.tolist() == [2.0, 3.0, 4.0]  # each point keeps its own variance
