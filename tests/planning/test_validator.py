"""The independent validator catches broken plans (so a passing plan means something)."""

from __future__ import annotations

import copy

import numpy as np
from plan_validator import violations
from planning_helpers import limits_for, load

from runtime.planning import Goal, Planner, PlannerConfig
from runtime.planning.plan_message import result_document
from runtime.swing import swing_path


def _planned(name, seed=0):
    sc = load(name)
    grid = sc.rasterise()
    config = PlannerConfig()
    planner = Planner(grid, config)
    result = planner.plan(planner.start_stance(*sc.start),
                          Goal(*sc.goal_position, sc.goal_radius), seed=seed)
    assert result.ok
    return sc, grid, limits_for(config), result_document(result, config.foot)


def test_footstep_on_the_platform_edge_is_caught():
    _, grid, limits, doc = _planned("obstacle-avoidance")
    assert violations(doc, grid, limits) == []
    bad = copy.deepcopy(doc)
    bad["footsteps"][0].update(x=0.45, y=0.0)  # straddles the platform's near edge
    assert any("R2" in v for v in violations(bad, grid, limits))


def test_wrong_height_and_height_step_are_caught():
    _, grid, limits, doc = _planned("simple-staircase-4cm")
    bad = copy.deepcopy(doc)
    bad["footsteps"][0]["z"] += 0.05
    found = violations(bad, grid, limits)
    assert any("R2" in v for v in found) and any("R1" in v for v in found)


def test_swing_too_low_or_not_the_shared_path_is_caught():
    _, grid, limits, doc = _planned("simple-staircase-4cm")
    feet = {s: doc["start"][s] for s in ("left", "right")}
    j = 0
    while True:  # find the step up onto the 4 cm patch
        step = doc["footsteps"][j]
        before = feet[step["side"]]
        if step["z"] > before["z"] + 0.03:
            break
        feet[step["side"]] = step
        j += 1
    bad = copy.deepcopy(doc)
    start = [before["x"], before["y"], before["z"], before["yaw"]]
    end = [step["x"], step["y"], step["z"], step["yaw"]]
    n = len(step["swing"])
    low = swing_path(np.array(start), np.array(end), -0.04, np.linspace(0, 1, n))
    # the shared path with its apex at the lower foothold: the foot moves into the riser
    bad["footsteps"][j].update(swing_height=-0.04, swing=low[:, :3].tolist())
    limits.h_min = -0.04
    assert any("R3" in v for v in violations(bad, grid, limits))
    bad = copy.deepcopy(doc)
    bad["footsteps"][j]["swing"][n // 2][2] += 0.01
    assert any("swing_path" in v for v in violations(bad, grid, limits))


def test_missing_the_goal_and_moving_a_foot_twice_are_caught():
    _, grid, limits, doc = _planned("flat-10-steps")
    assert violations(doc, grid, limits, goal=(0.9, 0.0, 0.1)) == []
    assert violations(doc, grid, limits, goal=(2.0, 0.0, 0.1))
    bad = copy.deepcopy(doc)
    bad["footsteps"].insert(1, copy.deepcopy(bad["footsteps"][0]))
    assert any("twice" in v for v in violations(bad, grid, limits))
