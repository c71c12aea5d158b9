"""The planner warm-up compiles every kernel signature that planning real maps needs."""

from __future__ import annotations

import numpy as np
from planning_helpers import load, noisy

from protocol.mapfile import GridMap
from runtime.config import load_config
from runtime.planning import Goal, Planner, PlannerConfig
from runtime.planning.warmup import JitWatch, compiled_signatures, warm_up_planner


def _read_only(grid: GridMap) -> GridMap:
    """The map as a decoded wire message holds it: a read-only buffer."""
    data = np.frombuffer(grid.elevation.tobytes(), dtype=np.float32).reshape(grid.elevation.shape)
    assert not data.flags.writeable
    return GridMap(elevation=data, resolution=grid.resolution, origin=grid.origin)


def test_after_the_warm_up_real_plans_specialise_nothing():
    config = load_config(PlannerConfig, None,
                         ["algorithm=anytime", "catalogue.preset=thesis",
                          "feasibility.flatness_tolerance=0.007", "astar.max_expansions=3000",
                          "anytime.expansions=3000"])
    warm_up_planner(config)
    assert any("check_packed" in s for s in compiled_signatures())  # the edge check
    watch = JitWatch()
    try:
        for name in ("obstacle-avoidance", "stair-climbing-unknown"):
            sc = load(name)
            truth = sc.rasterise()
            for grid in (truth, _read_only(noisy(truth, 0.002, 0)),
                         GridMap(elevation=truth.elevation.astype(np.float64),
                                 resolution=truth.resolution, origin=truth.origin)):
                planner = Planner(grid, config)
                start = planner.start_stance(*sc.start)
                goal = Goal(*sc.goal_position, sc.goal_radius)
                for algorithm in ("rrt", "anytime", "astar"):
                    result = planner.plan(start, goal, seed=1, algorithm=algorithm)
                    if result.ok:
                        planner.replan(result, len(result.footsteps) // 2, seed=2)
        assert watch.new() == []
    finally:
        watch.close()


def test_the_watch_sees_a_new_signature():
    from runtime.angles import wrap_angle

    watch = JitWatch()
    try:
        wrap_angle(1.0)  # float: compiled by any planning
        watch.mark()
        wrap_angle(np.float32(1.0))  # a float32 scalar: another signature
        assert any("wrap_angle" in s for s in watch.new())
    finally:
        watch.close()
