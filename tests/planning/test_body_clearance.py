"""Body clearance: a box beside the way, taller than NAO's wrists, keeps the whole robot off it.

R2 and R3 keep the soles (and their swing) off obstacles; NAO's arms reach
0.176 m to each side of its feet midpoint (config/planner.toml's
``body_half_width``), wider than the feet: a plan that only keeps its soles
off a 25 cm box beside the way walks its wrists into it (explore-moving-box,
through the stack). Lower obstacles pass under the arms: plans beside them
stay as they were.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from protocol.mapfile import GridMap
from runtime.daemons.walk_blocking import BLOCK_SLACK_M, blocking_config
from runtime.planning.config import load_planning
from runtime.planning.model import Goal
from runtime.planning.planner import Planner

RES = 0.01  # [m]
BOX_Y = (0.13, 0.45)  # [m] the box beside the straight way to the goal, x 0.35 .. 0.65
GOAL = Goal(1.0, 0.0, 0.10)


def _map(height: float, near_edge: float = BOX_Y[0]) -> GridMap:
    n = 160
    origin = np.array([-0.3, -0.8])
    x, y = np.meshgrid(origin[0] + (np.arange(n) + 0.5) * RES,
                       origin[1] + (np.arange(n) + 0.5) * RES)
    elevation = np.zeros((n, n), np.float32)
    elevation[(x > 0.35) & (x < 0.65) & (y > near_edge) & (y < BOX_Y[1])] = height
    return GridMap(elevation=elevation, resolution=RES, origin=origin)


@pytest.fixture(scope="module")
def shipped():
    setup = load_planning("config/planner.toml", ["feasibility.flatness_tolerance=0.0",
                                                  "anytime.expansions=3000"])
    return setup.config, setup.capability


def _plan(grid: GridMap, config, capability):
    planner = Planner(grid, config, capability)
    result = planner.plan(planner.start_stance(0.0, 0.0, 0.0), GOAL, seed=0)
    assert result.ok, result.reason
    return result


def _nearest_midpoint_y(result) -> float:
    """[m] how far the stances beside the box come towards it (the largest midpoint y there)."""
    ys = [result.stance_after(k).midpoint[1] for k in range(len(result.footsteps) + 1)
          if 0.28 < result.stance_after(k).midpoint[0] < 0.72]
    return max(ys)


def test_the_arms_keep_off_a_box_beside_the_way_that_the_soles_would_clear(shipped):
    config, capability = shipped
    assert config.feasibility.body_half_width >= 0.176  # NAO's arm reach, measured
    tall = _map(0.25)
    off = dataclasses.replace(config, feasibility=dataclasses.replace(config.feasibility,
                                                                      body_half_width=0.0))
    soles_only = _plan(tall, off, capability)
    # the soles alone pass the box within arm's reach (the wrists 0.176 m out would touch it)
    assert BOX_Y[0] - _nearest_midpoint_y(soles_only) < 0.176
    with_body = _plan(tall, config, capability)
    assert BOX_Y[0] - _nearest_midpoint_y(with_body) >= config.feasibility.body_half_width
    # and the remaining steps of the soles-only plan are refused on that map
    planner = Planner(tall, config, capability)
    assert planner.check_footsteps(soles_only.start, soles_only.footsteps) >= 0
    # the planner daemon stops a walk only for what map noise does not explain: the box
    # 1 cm nearer than when the plan (which hugs the clearance) was made stops nothing
    nearer = _map(0.25, BOX_Y[0] - 0.01)
    assert Planner(nearer, blocking_config(config)).check_footsteps(
        with_body.start, with_body.footsteps, z_tolerance=BLOCK_SLACK_M,
        unknown_breaks=False) == -1


def test_an_obstacle_lower_than_the_arms_changes_no_plan(shipped):
    config, capability = shipped
    low = _map(0.12)  # a platform as in explore-behind-platform: the arms pass over it
    off = dataclasses.replace(config, feasibility=dataclasses.replace(config.feasibility,
                                                                      body_half_width=0.0))
    a, b = _plan(low, config, capability), _plan(low, off, capability)
    assert [s.pose.tolist() for s in a.footsteps] == [s.pose.tolist() for s in b.footsteps]
