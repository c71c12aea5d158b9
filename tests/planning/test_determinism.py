"""A plan depends only on (map, start, goal, seed, config): not on time, not on the machine's load."""

from __future__ import annotations

import subprocess
import sys

import pytest
from planning_helpers import load, noisy

from runtime.config import load_config
from runtime.daemons.planner import PlannerDaemonConfig
from runtime.planning import Goal, Planner

HOG_SECONDS = 30  # each hog stops itself after this long, whatever happens to the test


def _shipped_planner_config():
    return load_config(PlannerDaemonConfig, "config/planner.toml").planner


def _plan(planner, sc, seed):
    result = planner.plan(planner.start_stance(*sc.start), Goal(*sc.goal_position, sc.goal_radius),
                          seed=seed)
    assert result.ok, result.reason
    assert not result.stats.capped, "the wall-clock safety cap cut the plan"
    return [(s.side, s.x, s.y, s.z, s.yaw, s.swing_height) for s in result.footsteps]


@pytest.fixture
def cpu_hogs():
    """Two busy processes (one per core of the project machine), bounded in time."""
    hogs = []

    def start():
        for _ in range(2):
            hogs.append(subprocess.Popen([sys.executable, "-c",
                                          f"import time\nt = time.time() + {HOG_SECONDS}\n"
                                          "while time.time() < t: pass\n"]))
    yield start
    for hog in hogs:
        hog.kill()
        hog.wait(5)


def test_same_plan_twice_and_under_a_cpu_hog(cpu_hogs):
    """The shipped configuration (anytime) on a noisy stair map, as from depth: the plan made
    quietly, again, and with every core busy, is the same plan."""
    sc = load("stair-climbing-unknown")
    grid = noisy(sc.rasterise(), 0.002, 0)
    config = _shipped_planner_config()
    assert config.algorithm == "anytime"
    quiet = _plan(Planner(grid, config), sc, seed=0)
    assert _plan(Planner(grid, config), sc, seed=0) == quiet
    cpu_hogs()
    assert _plan(Planner(grid, config), sc, seed=0) == quiet


def test_same_plan_under_a_cpu_hog_where_the_heuristic_tables_are_built(cpu_hogs):
    """Obstacle-avoidance (its ground truth, as `stairs sim run` plans it): the anytime passes
    build the lattice and per-foot tables of a new map inside the plan, which the wall-clock
    safety cap counts; with every core busy the plan is still the quiet one."""
    sc = load("obstacle-avoidance")
    config = load_config(PlannerDaemonConfig, "config/planner.toml",
                         ["planner.feasibility.flatness_tolerance=0.0"]).planner
    quiet_planner = Planner(sc.rasterise(), config)
    quiet = _plan(quiet_planner, sc, seed=0)
    assert any(key[-1] for key in quiet_planner._cost_to_go), "no lattice tables built"
    cpu_hogs()
    assert _plan(Planner(sc.rasterise(), config), sc, seed=0) == quiet
