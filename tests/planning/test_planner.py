"""Planner behaviour: validity on random worlds, failure, determinism, A*, anytime, replanning."""

from __future__ import annotations

import copy
import math
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st
from plan_validator import violations
from planning_helpers import limits_for, load

from protocol.errors import ScenarioError
from protocol.mapfile import GridMap
from protocol.scenario import parse_scenario
from runtime.config import load_config
from runtime.planning import Goal, Planner, PlannerConfig
from runtime.planning.feasibility import SwingBasis
from runtime.planning.plan_message import result_document
from runtime.swing import sample_phases, swing_path


def _world(patches, goal=(1.0, 0.0), radius=0.1, resolution=0.02):
    return parse_scenario({
        "name": "t", "robot": {"start": [0.0, 0.0, 0.0]},
        "goal": {"position": list(goal), "radius": radius},
        "map": {"source": "ground-truth", "resolution": resolution},
        "patch": [{"center": list(c), "size": list(s), "height": h, "yaw": y}
                  for c, s, h, y in patches]})


def _valid(result, grid, config, goal):
    return violations(result_document(result, config.foot), grid, limits_for(config),
                      goal=(goal.x, goal.y, goal.radius))


# -- random World of Stairs: every plan returned is valid --------------------------------

patch_strategy = st.tuples(
    st.tuples(st.floats(0.3, 1.3), st.floats(-0.6, 0.6)),  # centre clear of the start
    st.tuples(st.floats(0.1, 0.5), st.floats(0.1, 0.8)),
    st.sampled_from([0.01, 0.02, 0.03, 0.04, 0.06, 0.10]),
    st.sampled_from([0.0, 0.0, 0.3, -0.5]))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(patches=st.lists(patch_strategy, min_size=1, max_size=4),
       goal=st.tuples(st.floats(0.6, 1.5), st.floats(-0.5, 0.5)),
       seed=st.integers(0, 2**31 - 1),
       preset=st.sampled_from(["default", "thesis"]))
def test_random_worlds_every_plan_is_valid(patches, goal, seed, preset):
    try:
        sc = _world(patches, goal=goal, resolution=0.02)
    except ScenarioError:
        assume(False)  # overlapping patches at different heights: not a World of Stairs
    grid = sc.rasterise()
    config = load_config(PlannerConfig, None, [f"catalogue.preset={preset}",
                                                "rrt.i_max=1500"])
    planner = Planner(grid, config)
    start = planner.start_stance(0.0, 0.0, 0.0)
    target = Goal(goal[0], goal[1], 0.1)
    result = planner.plan(start, target, seed=seed)
    assert result.status in ("ok", "failed")
    event("plan found" if result.ok else "no plan within i_max")
    if result.ok:
        assert _valid(result, grid, config, target) == []
        assert result.stats.iterations <= 1500
    else:
        assert result.reason and result.stats.iterations == 1500



# -- impossible goals ----------------------------------------------------------------------

def _walled_goal():
    # a 20 cm wall (>> dz_max, >> h_max) all around the goal
    wall = 0.20
    return _world([((1.0, 0.35), (0.7, 0.1), wall, 0.0), ((1.0, -0.35), (0.7, 0.1), wall, 0.0),
                   ((0.7, 0.0), (0.1, 0.6), wall, 0.0), ((1.3, 0.0), (0.1, 0.6), wall, 0.0)],
                  goal=(1.0, 0.0))


@pytest.mark.parametrize("algorithm", ["rrt", "astar", "anytime"])
def test_walled_off_goal_fails_with_a_reason(algorithm):
    grid = _walled_goal().rasterise()
    config = load_config(PlannerConfig, None, ["rrt.i_max=2000", "anytime.expansions=3000",
                                                "astar.max_expansions=5000"])
    planner = Planner(grid, config)
    result = planner.plan(planner.start_stance(0.0, 0.0, 0.0), Goal(1.0, 0.0, 0.1), seed=1,
                          algorithm=algorithm)
    assert result.status == "failed"
    assert result.reason
    assert result.footsteps == []
    if algorithm == "rrt":
        assert result.stats.iterations == 2000
        assert "i_max" in result.reason


# -- determinism and the compiled loop -----------------------------------------------------

def _steps(result):
    return [(s.side, s.x, s.y, s.z, s.yaw, s.swing_height) for s in result.footsteps]


def test_same_seed_same_plan_and_seeds_differ():
    sc = load("obstacle-avoidance")
    planner = Planner(sc.rasterise(), PlannerConfig())
    start = planner.start_stance(*sc.start)
    goal = Goal(*sc.goal_position, sc.goal_radius)
    a, b = planner.plan(start, goal, seed=7), planner.plan(start, goal, seed=7)
    assert _steps(a) == _steps(b)
    assert a.stats.iterations == b.stats.iterations
    others = {tuple(_steps(planner.plan(start, goal, seed=s))) for s in range(3)}
    assert len(others) > 1


def test_compiled_loop_matches_the_python_loop():
    sc = load("multiple-staircases-up")
    grid = sc.rasterise()
    goal = Goal(*sc.goal_position, sc.goal_radius)
    fast = Planner(grid, PlannerConfig())
    slow = Planner(grid, load_config(PlannerConfig, None, ["rrt.jit=false"]))
    for seed in (0, 3):
        a = fast.plan(fast.start_stance(*sc.start), goal, seed=seed)
        b = slow.plan(slow.start_stance(*sc.start), goal, seed=seed)
        assert a.ok and b.ok
        assert _steps(a) == _steps(b)
        assert a.stats.tree_size == b.stats.tree_size


def test_swing_basis_is_the_shared_swing_path():
    basis = SwingBasis.from_swing_path(31)
    rng = np.random.default_rng(0)
    for _ in range(20):
        a = rng.uniform(-1, 1, 4)
        b = rng.uniform(-1, 1, 4)
        np.testing.assert_allclose(basis.evaluate(a, b, 0.04),
                                   swing_path(a, b, 0.04, sample_phases(31)), atol=1e-12)


def test_unknown_cells_are_never_stepped_on():
    sc = _world([], goal=(1.0, 0.0))
    grid = sc.rasterise()
    elevation = grid.elevation.copy()
    xs, ys = grid.cell_centers()
    band = (xs > 0.3) & (xs < 0.7)
    elevation[:, band] = np.nan  # unknown strip across the way, except a gap on the left
    gap = (ys > 0.02) & (ys < 0.45)
    elevation[np.ix_(gap, band)] = 0.0
    grid = GridMap(elevation=elevation, resolution=grid.resolution, origin=grid.origin)
    planner = Planner(grid, PlannerConfig())
    result = planner.plan(planner.start_stance(0.0, 0.0, 0.0), Goal(1.0, 0.0, 0.1), seed=0)
    assert result.ok, result.reason
    assert _valid(result, grid, PlannerConfig(), Goal(1.0, 0.0, 0.1)) == []
    crossing = [s for s in result.footsteps if 0.3 < s.x < 0.7]
    assert crossing and all(s.y > 0.02 for s in crossing)  # it went through the gap


# -- A*: the optimal reference ---------------------------------------------------------------

@pytest.mark.parametrize("name", ["simple-staircase-4cm", "multiple-staircases-up",
                                  "ordinary-stairs"])
def test_astar_is_valid_and_never_longer_than_rrt(name):
    sc = load(name)
    grid = sc.rasterise()
    config = PlannerConfig()
    planner = Planner(grid, config)
    start = planner.start_stance(*sc.start)
    goal = Goal(*sc.goal_position, sc.goal_radius)
    best = planner.plan(start, goal, algorithm="astar")
    assert best.ok, best.reason
    assert _valid(best, grid, config, goal) == []
    for seed in range(4):
        rrt = planner.plan(start, goal, seed=seed)
        assert rrt.ok
        assert len(best.footsteps) <= len(rrt.footsteps)


def test_astar_finds_the_known_optimum_on_flat_ground():
    """Flat floor, goal 0.9 m ahead: with steps of at most s = long_step ahead of the
    other foot, the midpoint is at most n s - s/2 after n steps (the first step moves
    it s/2), so ceil((0.8 + s/2) / s) steps is a lower bound; straight long steps
    achieve it."""
    sc = load("flat-10-steps")
    config = PlannerConfig()
    planner = Planner(sc.rasterise(), config)
    result = planner.plan(planner.start_stance(0.0, 0.0, 0.0), Goal(0.9, 0.0, 0.1),
                          algorithm="astar")
    assert result.ok
    s = config.catalogue.long_step
    assert len(result.footsteps) == math.ceil((0.9 - 0.1 + s / 2) / s)


# -- anytime -------------------------------------------------------------------------------

class FakeClock:
    """Deterministic time: every reading advances by ``tick`` seconds."""

    def __init__(self, tick: float) -> None:
        self.t = 0.0
        self.tick = tick

    def __call__(self) -> float:
        self.t += self.tick
        return self.t


def test_anytime_improves_and_stays_valid():
    sc = load("obstacle-avoidance")
    grid = sc.rasterise()
    config = PlannerConfig()
    planner = Planner(grid, config)
    start = planner.start_stance(*sc.start)
    goal = Goal(*sc.goal_position, sc.goal_radius)
    first = planner.plan(start, goal, seed=0)
    # a clock that never reaches the cap: this test is about the search, not the machine
    result = planner.plan(start, goal, seed=0, algorithm="anytime", cap_clock=FakeClock(1e-9))
    assert result.ok and not result.stats.capped
    costs = [c for *_, c in result.stats.history]
    assert costs == sorted(costs, reverse=True) and len(set(costs)) == len(costs)
    assert result.stats.history[0][2] == len(first.footsteps)  # first: plain Algorithm 1
    assert len(result.footsteps) == result.stats.history[-1][2] < len(first.footsteps)
    assert _valid(result, grid, config, goal) == []


def test_anytime_budget_is_counted_not_timed():
    """The same plan on a fast and on a slow machine: time does not enter the budget."""
    sc = load("multiple-staircases-up")
    planner = Planner(sc.rasterise(), PlannerConfig())
    start = planner.start_stance(*sc.start)
    goal = Goal(*sc.goal_position, sc.goal_radius)
    fast = planner.plan(start, goal, seed=3, algorithm="anytime", cap_clock=FakeClock(1e-6))
    slow = planner.plan(start, goal, seed=3, algorithm="anytime", cap_clock=FakeClock(1e-3))
    assert fast.ok and not fast.stats.capped and not slow.stats.capped
    assert _steps(fast) == _steps(slow)
    assert fast.stats.iterations == slow.stats.iterations


def test_the_cap_counts_the_planning_thread_s_cpu_time():
    """A loaded host stretches the wall time, not the thread's CPU time: the cap's default."""
    from runtime.planning.planner import CAP_CLOCK

    assert CAP_CLOCK is time.thread_time
    before = time.thread_time()
    time.sleep(0.2)  # wall time passes, this thread computes nothing
    assert time.thread_time() - before < 0.05


def test_the_cap_only_cuts_and_says_so():
    sc = load("obstacle-avoidance")
    config = load_config(PlannerConfig, None, ["anytime.time_cap=0.05"])
    planner = Planner(sc.rasterise(), config)
    start = planner.start_stance(*sc.start)
    goal = Goal(*sc.goal_position, sc.goal_radius)
    cut = planner.plan(start, goal, seed=0, algorithm="anytime", cap_clock=FakeClock(0.02))
    assert cut.stats.capped
    full = planner.plan(start, goal, seed=0, algorithm="anytime",
                        cap_clock=FakeClock(1e-9))
    assert not full.stats.capped and full.stats.iterations > cut.stats.iterations


def test_anytime_reaches_the_optimum_on_ordinary_stairs():
    sc = load("ordinary-stairs")
    grid = sc.rasterise()
    planner = Planner(grid, PlannerConfig())
    start = planner.start_stance(*sc.start)
    goal = Goal(*sc.goal_position, sc.goal_radius)
    optimum = planner.plan(start, goal, algorithm="astar")
    result = planner.plan(start, goal, seed=1, algorithm="anytime", cap_clock=FakeClock(1e-9))
    assert optimum.ok and result.ok and result.stats.optimal
    assert len(result.footsteps) == len(optimum.footsteps)
    assert _valid(result, grid, PlannerConfig(), goal) == []


# -- replanning ----------------------------------------------------------------------------

def test_replan_on_an_unchanged_map_reuses_the_plan():
    sc = load("obstacle-avoidance")
    grid = sc.rasterise()
    planner = Planner(grid, PlannerConfig())
    goal = Goal(*sc.goal_position, sc.goal_radius)
    result = planner.plan(planner.start_stance(*sc.start), goal, seed=2)
    assert result.ok
    k = len(result.footsteps) // 2
    again = planner.replan(result, k)
    assert again.ok
    assert again.stats.iterations == 0 and again.stats.reused > 0
    assert again.start == result.stance_after(k)
    assert len(again.footsteps) <= len(result.footsteps) - k
    assert _valid(again, grid, PlannerConfig(), goal) == []


def test_replan_after_the_map_changes_under_the_remaining_steps():
    sc = load("flat-10-steps")
    grid = sc.rasterise()
    config = PlannerConfig()
    goal = Goal(0.9, 0.0, 0.1)
    planner = Planner(grid, config)
    result = planner.plan(planner.start_stance(0.0, 0.0, 0.0), goal, seed=0)
    assert result.ok and len(result.footsteps) >= 4
    k = 1
    stance = result.stance_after(k)
    # a box appears where a later step lands, clear of the feet standing at stance k
    far = [j for j, s in enumerate(result.footsteps) if j >= k and min(
        math.hypot(s.x - f.x, s.y - f.y) for f in (stance.left, stance.right)) > 0.25]
    assert far
    hit = result.footsteps[far[0]]
    elevation = grid.elevation.copy()
    xs, ys = grid.cell_centers()
    gx, gy = np.meshgrid(xs, ys)
    elevation[(np.abs(gx - hit.x) < 0.06) & (np.abs(gy - hit.y) < 0.05)] = 0.15
    changed = GridMap(elevation=elevation, resolution=grid.resolution, origin=grid.origin)
    planner = Planner(changed, config)
    # the step onto the box fails, or an earlier swing past it does
    assert 0 <= planner.check_footsteps(stance, result.footsteps[k:]) <= far[0] - k
    again = planner.replan(result, k, seed=4)
    assert again.ok, again.reason
    assert again.start == result.stance_after(k)
    assert _valid(again, changed, config, goal) == []
    assert again.stats.reused > 0


def test_replan_to_a_moved_goal():
    sc = load("flat-10-steps")
    grid = sc.rasterise()
    planner = Planner(grid, PlannerConfig())
    result = planner.plan(planner.start_stance(0.0, 0.0, 0.0), Goal(0.9, 0.0, 0.1), seed=0)
    assert result.ok
    moved = Goal(0.6, 0.3, 0.1)
    again = planner.replan(copy.deepcopy(result), 2, goal=moved, seed=1)
    assert again.ok
    assert _valid(again, grid, PlannerConfig(), moved) == []
    assert planner.check_footsteps(again.start, again.footsteps) == -1
