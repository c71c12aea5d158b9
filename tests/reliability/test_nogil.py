"""Planning kernels run without the GIL: a long plan never stalls the mapping thread.

The planner daemon maps (a Python thread fusing depth frames) while it plans.
A compiled kernel that holds the GIL stops every other Python thread for its
whole run: an A* ``expand`` call runs 20-120 ms on the thesis' obstacle
course (256 expansions a call). Here a Python thread beats every millisecond while an anytime plan
runs in another; with the GIL held no beat can fall inside a kernel call, with
it released they do.
"""

import threading
import time
from pathlib import Path

import pytest

import runtime.angles as angles
import runtime.capability as capability
import runtime.planning.astar as astar
import runtime.planning.astar_kernels as astar_kernels
import runtime.planning.dial_kernels as dial_kernels
import runtime.planning.feasibility_kernels as feasibility_kernels
import runtime.planning.foot_bound_kernels as foot_bound_kernels
import runtime.planning.lattice_kernels as lattice_kernels
import runtime.planning.rrt_kernels as rrt_kernels
import runtime.planning.step_cost as step_cost
import runtime.planning.terrain_kernels as terrain_kernels
import runtime.planning.tree_kernels as tree_kernels
from protocol.scenario import load_scenario
from runtime.planning.config import load_planning
from runtime.planning.model import Goal
from runtime.planning.planner import Planner

SCENARIO = "config/scenarios/obstacle-avoidance.toml"
LONG_CALL_S = 0.02  # [s] kernel calls at least this long are checked (~20 beats of the ticker)


KERNEL_MODULES = [angles, capability, terrain_kernels, feasibility_kernels, dial_kernels,
                  lattice_kernels, foot_bound_kernels, tree_kernels, step_cost, astar_kernels,
                  rrt_kernels]


def test_every_planning_module_with_kernels_is_checked():
    # a new kernel module is checked too: every planning source that compiles a function
    with_kernels = {f"runtime.planning.{path.stem}"
                    for path in Path("runtime/planning").glob("*.py") if "@njit" in path.read_text()}
    assert with_kernels - {m.__name__ for m in KERNEL_MODULES} == set()


@pytest.mark.parametrize("module", KERNEL_MODULES, ids=lambda m: m.__name__)
def test_every_planning_kernel_releases_the_gil(module):
    # the module's own kernels (one called from another runs inside it, GIL or not)
    dispatchers = {name: f for name, f in vars(module).items() if hasattr(f, "targetoptions")
                   and f.py_func.__module__ == module.__name__}
    assert dispatchers
    holding = [name for name, f in dispatchers.items() if not f.targetoptions.get("nogil")]
    assert not holding, f"compiled with the GIL held: {holding}"


def test_a_python_thread_runs_while_the_planner_expands(monkeypatch):
    scenario = load_scenario(SCENARIO)
    setup = load_planning("config/planner.toml", ["feasibility.flatness_tolerance=0.0"])
    planner = Planner(scenario.rasterise(), setup.config, setup.capability)
    x, y, yaw = scenario.start
    start = planner.start_stance(x, y, yaw)
    goal = Goal(*scenario.goal_position, 0.1)
    planner.plan(start, goal, seed=0)  # compiled (or loaded) before anything is measured
    calls: list[tuple[float, float]] = []  # [s] (start, end) of each expand call
    expand = astar_kernels.expand

    def timed_expand(*args, **kwargs):
        began = time.perf_counter()
        try:
            return expand(*args, **kwargs)
        finally:
            calls.append((began, time.perf_counter()))

    monkeypatch.setattr(astar_kernels, "expand", timed_expand)
    # 16x the expansions per call between the wall-clock checks: calls of 50-200 ms, so
    # that a held GIL could not hide between them
    monkeypatch.setattr(astar, "SEARCH_CHUNK", 16 * astar.SEARCH_CHUNK)
    beats: list[float] = []
    done = threading.Event()

    def mapping_like_thread():
        while not done.is_set():
            beats.append(time.perf_counter())
            time.sleep(0.001)

    ticker = threading.Thread(target=mapping_like_thread, daemon=True)
    ticker.start()
    try:
        result = planner.plan(start, goal, seed=1)
    finally:
        done.set()
        ticker.join(5.0)
    assert result.ok
    long_calls = [(a, b) for a, b in calls if b - a >= LONG_CALL_S]
    assert long_calls, ("the anytime passes run long expand calls on this map: "
                        f"{len(calls)} calls, longest {max(b - a for a, b in calls) * 1e3:.1f} ms")
    inside = sum(1 for t in beats for a, b in long_calls if a < t < b)
    # with the GIL held by the kernel at most one or two beats slip in at each call's ends
    # (the switch before the native call); released, about one beat per ms of kernel
    assert inside >= 4 * len(long_calls), (
        f"{inside} beats inside {len(long_calls)} expand calls of "
        f"{sum(b - a for a, b in long_calls) * 1e3:.0f} ms")
    print(f"{inside} beats of a Python thread inside {len(long_calls)} expand calls "
          f"({sum(b - a for a, b in long_calls) * 1e3:.0f} ms)")
