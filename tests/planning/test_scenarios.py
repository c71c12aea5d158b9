"""Plans on the thesis scenario maps, checked by the independent validator."""

from __future__ import annotations

import os

import numpy as np
import pytest
from plan_validator import violations
from planning_helpers import limits_for, load, noisy, scenario_paths

from protocol.scenario import load_scenario
from runtime.config import load_config
from runtime.planning import Goal, Planner, PlannerConfig
from runtime.planning.cli import document

SEEDS = (0, 1, 2)


def _plan(sc, grid, config, seed):
    planner = Planner(grid, config)
    start = planner.start_stance(*sc.start)
    goal = Goal(*sc.goal_position, sc.goal_radius)
    return planner.plan(start, goal, seed=seed)


@pytest.mark.parametrize("path", scenario_paths(), ids=os.path.basename)
def test_every_scenario_is_planned_and_valid(path):
    sc = load_scenario(path)
    grid = sc.rasterise()
    config = PlannerConfig()
    for seed in SEEDS:
        result = _plan(sc, grid, config, seed)
        assert result.ok, result.reason
        doc = document(result, config)
        assert violations(doc, grid, limits_for(config),
                          goal=(*sc.goal_position, sc.goal_radius)) == []


def test_obstacle_avoidance_never_steps_on_the_platform():
    sc = load("obstacle-avoidance")
    grid = sc.rasterise()
    config = PlannerConfig()
    platform = max(p.height for p in sc.patches)
    for seed in range(5):
        result = _plan(sc, grid, config, seed)
        assert result.ok, result.reason
        for step in result.footsteps:
            # ground truth under the sole's corners and centre, not the planner's map
            c, s = np.cos(step.yaw), np.sin(step.yaw)
            local = np.array([[0, 0], [0.075, 0.0375], [0.075, -0.0375], [-0.075, 0.0375],
                              [-0.075, -0.0375]])
            xs = step.x + c * local[:, 0] - s * local[:, 1]
            ys = step.y + s * local[:, 0] + c * local[:, 1]
            assert np.all(sc.ground_height(xs, ys) < platform)
            assert step.z == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize("name", ["simple-staircase-2cm", "simple-staircase-3cm",
                                  "simple-staircase-4cm", "multiple-staircases-up",
                                  "ordinary-stairs", "stair-climbing-unknown"])
def test_stair_scenarios_reach_the_top(name):
    sc = load(name)
    grid = sc.rasterise()
    top = float(sc.ground_height(*sc.goal_position))
    assert top > 0.0
    for seed in SEEDS:
        result = _plan(sc, grid, PlannerConfig(), seed)
        assert result.ok, result.reason
        final = result.stance_after(len(result.footsteps))
        assert final.left.z == pytest.approx(top, abs=1e-6)
        assert final.right.z == pytest.approx(top, abs=1e-6)


def test_multiple_staircases_down_reaches_the_ground():
    sc = load("multiple-staircases-down")
    result = _plan(sc, sc.rasterise(), PlannerConfig(), 0)
    assert result.ok, result.reason
    final = result.stance_after(len(result.footsteps))
    assert final.left.z == pytest.approx(0.0, abs=1e-6)
    assert final.right.z == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize("name", ["obstacle-avoidance", "multiple-staircases-up",
                                  "simple-staircase-4cm"])
def test_thesis_catalogue_plans_the_thesis_scenarios(name):
    sc = load(name)
    grid = sc.rasterise()
    config = load_config(PlannerConfig, None, ["catalogue.preset=thesis"])
    result = _plan(sc, grid, config, 0)
    assert result.ok, result.reason
    assert violations(document(result, config), grid, limits_for(config),
                      goal=(*sc.goal_position, sc.goal_radius)) == []


def test_ordinary_stairs_need_the_default_catalogue():
    """With 10 cm steps a foot cannot go from one 24 cm tread to the next."""
    sc = load("ordinary-stairs")
    config = load_config(PlannerConfig, None, ["catalogue.preset=thesis", "rrt.i_max=3000"])
    result = _plan(sc, sc.rasterise(), config, 0)
    assert result.status == "failed"
    assert "i_max = 3000" in result.reason
    assert result.stats.iterations == 3000


def test_noisy_map_with_the_depth_tolerance():
    """Ground truth + 2 mm noise, R2 relaxed to 7 mm (thesis Ch. 5.5)."""
    sc = load("stair-climbing-unknown")
    truth = sc.rasterise()
    config = load_config(PlannerConfig, None, ["feasibility.flatness_tolerance=0.007"])
    for seed in SEEDS:
        grid = noisy(truth, 0.002, seed)
        result = _plan(sc, grid, config, seed)
        assert result.ok, result.reason
        doc = document(result, config)
        assert violations(doc, grid, limits_for(config),
                          goal=(*sc.goal_position, sc.goal_radius)) == []
        for step in result.footsteps:  # and each sole really is on one level
            c, s = np.cos(step.yaw), np.sin(step.yaw)
            u, v = np.meshgrid(np.linspace(-0.075, 0.075, 7), np.linspace(-0.0375, 0.0375, 5))
            heights = sc.ground_height(step.x + c * u - s * v, step.y + s * u + c * v)
            assert np.ptp(heights) == 0.0
            assert step.z == pytest.approx(heights.flat[0], abs=0.007)


def test_noise_beyond_the_tolerance_is_not_stepped_on():
    """With 0 tolerance on a noisy map no sole is flat: the planner fails, it does not cheat."""
    sc = load("simple-staircase-2cm")
    grid = noisy(sc.rasterise(), 0.002, 0)
    config = load_config(PlannerConfig, None, ["rrt.i_max=500"])
    planner = Planner(grid, config)
    start = planner.start_stance(*sc.start)
    result = planner.plan(start, Goal(*sc.goal_position, sc.goal_radius), seed=0)
    assert result.status == "failed"
    assert result.stats.rejections.get("R2 uneven", 0) > 0
