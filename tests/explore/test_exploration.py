"""Staging towards a goal the robot has not seen: around what it cannot climb, over what it knows."""

import math

import numpy as np

from protocol.mapfile import GridMap
from runtime.planning.exploration import distance_to_goal, staging_point

RES = 0.01


def _map(known_up_to_x=1.25):
    """4 m x 4 m around the robot: a 10 cm platform at x 0.8 .. 1.2, |y| < 0.5; beyond unseen."""
    n = 400
    origin = np.array([-2.0, -2.0])
    centres = origin[0] + (np.arange(n) + 0.5) * RES
    x, y = np.meshgrid(centres, centres)
    elevation = np.zeros((n, n), np.float32)
    elevation[(x > 0.8) & (x < 1.2) & (np.abs(y) < 0.5)] = 0.10
    elevation[x > known_up_to_x] = np.nan
    return GridMap(elevation=elevation, resolution=RES, origin=origin)


def test_the_way_to_a_hidden_goal_goes_around_a_platform_too_tall_to_climb():
    field = distance_to_goal(_map(), 2.5, 0.0, step_height=0.045)
    straight = 2.5
    assert field.at(0.0, 0.0) > straight + 0.3  # around the platform, not over it
    assert math.isfinite(field.at(1.0, 0.7))
    point = staging_point(field, 0.0, 0.0, reach=1.5)
    assert point is not None
    sx, sy = point
    # beside the platform (not on it, not in front of it), nearer to the goal than the robot
    assert abs(sy) > 0.5 and sx > 0.5
    assert field.at(sx, sy) < field.at(0.0, 0.0) - 0.5


def test_a_climbable_step_is_walked_over_and_a_goal_off_the_map_still_has_a_way():
    grid = _map()
    grid.elevation[grid.elevation > 0.05] = 0.03  # a 3 cm step now
    field = distance_to_goal(grid, 5.0, 0.0, step_height=0.045)  # the goal is off the map
    assert field.at(0.0, 0.0) < 5.0 + 0.2
    point = staging_point(field, 0.0, 0.0, reach=1.5)
    assert point is not None and abs(point[1]) < 0.3 and point[0] > 1.0


def test_nothing_known_nearer_to_the_goal_gives_no_staging_point():
    grid = _map()
    field = distance_to_goal(grid, -1.5, 0.0, step_height=0.045)  # behind the robot
    # everything behind is known floor: the staging point is the goal side of the map
    point = staging_point(field, 0.0, 0.0, reach=1.5)
    assert point is not None and point[0] < -1.0
    walled = GridMap(elevation=np.full((100, 100), np.nan, np.float32), resolution=RES,
                     origin=np.array([-0.5, -0.5]))
    walled.elevation[40:60, 40:60] = 0.0  # the robot knows only the floor under it
    field = distance_to_goal(walled, 3.0, 0.0, step_height=0.045)
    assert staging_point(field, 0.0, 0.0) is None
