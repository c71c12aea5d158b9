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
from runtime.planning.plan_message import result_document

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
        doc = result_document(result, config.foot)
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
    assert violations(result_document(result, config.foot), grid, limits_for(config),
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
        doc = result_document(result, config.foot)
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


# -- overlapping boxes are their union, as the simulator builds them ------------------------

def _box_on_step():
    from protocol.scenario import parse_scenario

    return parse_scenario({
        "name": "u", "robot": {"start": [0.0, 0.0, 0.0]}, "goal": {"position": [1.0, 0.0]},
        "map": {"source": "ground-truth", "resolution": 0.01},
        "patch": [{"center": [0.6, 0.0], "size": [0.6, 1.0], "height": 0.03},  # a step
                  {"center": [0.6, 0.2], "size": [0.2, 0.2], "height": 0.10},  # a box on it
                  {"center": [0.6, -0.3], "size": [0.2, 0.2], "height": 0.01},  # hidden in it
                  {"center": [1.0, 0.0], "size": [0.2, 1.0], "height": 0.05}]})  # shares an edge


def test_overlapping_boxes_are_their_union():
    sc = _box_on_step()
    assert sc.ground_height(0.6, 0.2) == pytest.approx(0.10)  # the box's top
    assert sc.ground_height(0.6, 0.0) == pytest.approx(0.03)  # the step around it
    assert sc.ground_height(0.6, -0.3) == pytest.approx(0.03)  # a lower box inside: no hole
    assert sc.ground_height(0.95, 0.0) == pytest.approx(0.05)  # 0.9 .. 1.1, beside the step
    assert sc.ground_height(0.85, 0.0) == pytest.approx(0.03)
    grid = sc.rasterise()
    xs, ys = grid.cell_centers()
    gx, gy = np.meshgrid(xs, ys)
    expected = np.zeros_like(gx)
    for p in sc.patches:
        expected = np.where(p.contains(gx, gy), np.maximum(expected, p.height), expected)
    np.testing.assert_array_equal(grid.elevation, expected.astype(np.float32))


def test_the_simulator_builds_the_same_terrain():
    """Rays cast down in pybullet onto robot_sim.world's boxes hit the rasterised heights."""
    import pybullet as pb

    from robot_sim.world import build_world

    sc = _box_on_step()
    client = pb.connect(pb.DIRECT)
    try:
        build_world(client, sc)
        rng = np.random.default_rng(0)
        x = rng.uniform(0.2, 1.2, 400)
        y = rng.uniform(-0.55, 0.55, 400)
        # off the box edges by a millimetre: there the two answers differ by definition
        edges = [(p.center[0] - p.size[0] / 2, p.center[0] + p.size[0] / 2,
                  p.center[1] - p.size[1] / 2, p.center[1] + p.size[1] / 2) for p in sc.patches]
        clear = np.ones(x.shape, dtype=bool)
        for x0, x1, y0, y1 in edges:
            clear &= ~(np.isclose(x, x0, atol=1e-3) | np.isclose(x, x1, atol=1e-3)
                       | np.isclose(y, y0, atol=1e-3) | np.isclose(y, y1, atol=1e-3))
        x, y = x[clear], y[clear]
        hits = pb.rayTestBatch([[a, b, 1.0] for a, b in zip(x, y, strict=True)],
                               [[a, b, -0.1] for a, b in zip(x, y, strict=True)],
                               physicsClientId=client)
        simulated = np.array([h[3][2] for h in hits])
        np.testing.assert_allclose(simulated, sc.ground_height(x, y), atol=1e-4)
    finally:
        pb.disconnect(client)


@pytest.mark.parametrize("name", ["boxes-on-stairs", "box-on-platform"])
def test_scenarios_with_boxes_on_steps_are_planned_around_and_onto_them(name):
    from runtime.planning.config import load_planning

    sc = load(name)
    grid = sc.rasterise()
    setup = load_planning("config/planner.toml", ["feasibility.flatness_tolerance=0.0"])
    planner = Planner(grid, setup.config, setup.capability)
    start = planner.start_stance(*sc.start)
    result = planner.plan(start, Goal(*sc.goal_position, sc.goal_radius), seed=0)
    assert result.ok, result.reason
    doc = result_document(result, setup.config.foot)
    assert violations(doc, grid, limits_for(setup.config),
                      goal=(*sc.goal_position, sc.goal_radius)) == []
    tallest = max(p.height for p in sc.patches)
    for step in result.footsteps:  # never on the box too tall to step on
        assert step.z < tallest - 1e-6
    final = result.stance_after(len(result.footsteps))
    assert final.left.z == pytest.approx(float(sc.ground_height(*sc.goal_position)), abs=1e-6)
