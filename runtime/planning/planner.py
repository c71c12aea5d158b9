"""The footstep planner facade: one map, one configuration; plan, plan anytime, replan.

Usage::

    planner = Planner(grid, PlannerConfig())
    start = planner.start_stance(0.0, 0.0, 0.0)
    result = planner.plan(start, Goal(1.0, 0.0, 0.10), seed=0)
    result.footsteps  # [Footstep(side, pose (x, y, z, yaw), swing_height, swing), ...]

``config.algorithm`` chooses Algorithm 1 (``rrt``), the anytime variant
(``anytime``: Algorithm 1's first plan, improved by weighted A* within a
counted budget of ``anytime.expansions``) or the optimal reference (``astar``).
Every result depends only on the map, start, goal, seed and configuration.
"""

from __future__ import annotations

import copy
import itertools
import math
import time
from collections.abc import Callable

import numpy as np

from protocol.mapfile import GridMap
from runtime.angles import wrap_angle
from runtime.capability import Capability
from runtime.planning import astar, rrt
from runtime.planning.config import PlannerConfig
from runtime.planning.cost_to_go import CostToGo
from runtime.planning.feasibility import StepChecker
from runtime.planning.feasibility_kernels import (
    CODE_NAMES,
    CODE_OK,
    CODE_UNKNOWN,
    REJECTION_SLOTS,
)
from runtime.planning.model import Footstep, Goal, PlanResult, PlanStats, Stance, Tree

Clock = Callable[[], float]
CAP_CLOCK: Clock = time.thread_time  # [s] the safety cap's clock: the planning thread's CPU
#   time (the kernels run in it, nogil). On wall time, the stack's planner at load 10-19
#   (Nice=10 beside two simulations) was cut on 14 of 31 plans, the plans then load-dependent


def _rejection_counts(counts: np.ndarray) -> dict[str, int]:
    names = (*CODE_NAMES[1:], "bound")  # REJECTION_SLOTS counts
    return {name: int(n) for name, n in zip(names, counts, strict=True) if n}


def _rejection_text(counts: dict[str, int]) -> str:
    return ", ".join(f"{k} {v}" for k, v in counts.items()) or "none"


class Planner:
    """Footstep planning on one elevation map.

    Attributes:
        grid: The map.
        config: Planner configuration.
        capability: What the gait can walk (``runtime.capability``): every step
            planned satisfies it; None plans with R1-R3 and the catalogue alone.
        checker: R1-R3 and the capability on ``grid`` (shared by every algorithm).
    """

    def __init__(self, grid: GridMap, config: PlannerConfig | None = None,
                 capability: Capability | None = None) -> None:
        self.grid = grid
        self.config = config if config is not None else PlannerConfig()
        self.capability = capability
        self.checker = StepChecker(grid, self.config, capability)
        self._cost_to_go: dict[tuple[float, ...], CostToGo] = {}
        self.tables_ms = 0.0  # [ms] spent building heuristic tables (for latency reports)

    def cost_to_go(self, goal: Goal, yaw0: float, lattice: bool = True,
                   start: Stance | None = None) -> CostToGo:
        """The A* heuristic for ``goal`` on this map (built once, then cached).

        With ``astar.lattice_horizon`` its tables depend on ``start`` too.
        """
        feet = None
        if start is not None and self.config.astar.lattice_horizon > 0.0:
            feet = np.array([[start.left.x, start.left.y], [start.right.x, start.right.y]])
        key = (*_bound_key(goal, yaw0), lattice,
               *(() if feet is None else tuple(feet.ravel().round(9))))
        if key not in self._cost_to_go:
            t0 = time.perf_counter()
            self._cost_to_go[key] = CostToGo(self.checker, goal, yaw0, lattice, feet)
            self.tables_ms += 1e3 * (time.perf_counter() - t0)
        return self._cost_to_go[key]

    # -- stances -----------------------------------------------------------------------
    def start_stance(self, x: float, y: float, yaw: float, support: str | None = None) -> Stance:
        """Feet midpoint at (x, y) facing ``yaw``; z from the map (ValueError if unusable)."""
        return self.checker.stance_at(x, y, yaw, support or self.config.rrt.first_support)

    # -- results -----------------------------------------------------------------------
    def _footsteps(self, tree: Tree, vertices: list[int]) -> list[Footstep]:
        steps = []
        for parent, child in itertools.pairwise(vertices):
            end = tree.support[child]
            apex = float(tree.apex[child])
            steps.append(Footstep(
                side="left" if tree.support_left[child] else "right",
                pose=np.array(end, dtype=np.float64), swing_height=apex,
                swing=self.checker.swing_samples(tree.swing[parent], end, apex)))
        return steps

    def _result(self, start: Stance, goal: Goal, tree: Tree, vertex: int, stats: PlanStats,
                reason: str) -> PlanResult:
        if vertex < 0:
            return PlanResult("failed", reason, start, goal, [], tree, [], stats)
        vertices = tree.path_to(vertex)
        root = vertices[0]
        if root != 0:
            raise AssertionError("plan path must start at the root stance")
        return PlanResult("ok", None, start, goal, self._footsteps(tree, vertices), tree,
                          vertices, stats)

    # -- planning ----------------------------------------------------------------------
    def plan(self, start: Stance, goal: Goal, seed: int = 0, *,
             algorithm: str | None = None, clock: Clock = time.perf_counter,
             cap_clock: Clock = CAP_CLOCK) -> PlanResult:
        """Plan from the double-support ``start`` to ``goal`` (deterministic per seed).

        ``clock`` times the plan (``stats.time_ms``); ``cap_clock`` is what the
        anytime safety cap counts (default the thread's CPU time).
        """
        return self._plan_from(rrt.root_tree(start, self.grid.extent), start, goal, seed,
                               algorithm or self.config.algorithm, clock, reused=0,
                               cap_clock=cap_clock)

    def _plan_from(self, tree: Tree, start: Stance, goal: Goal, seed: int, algorithm: str,
                   clock: Clock, reused: int, cap_clock: Clock = CAP_CLOCK) -> PlanResult:
        t0 = clock()
        params = self.config.rrt
        if algorithm == "astar":
            out = astar.search(self.checker, tree, goal, self.config.astar,
                               heuristic=self.cost_to_go(goal, float(tree.support[0, 3])))
            stats = PlanStats(iterations=out.iterations, tree_size=tree.count,
                              rejections=_rejection_counts(out.rejections), algorithm="astar",
                              reused=reused, lower_bound=out.lower_bound)
            reason = (f"no stance in the goal region is reachable ({out.iterations} "
                      f"expansions, limit {self.config.astar.max_expansions}; rejected: "
                      f"{_rejection_text(stats.rejections)})")
        elif algorithm == "anytime":
            return self._anytime(tree, start, goal, seed, clock, reused, cap_clock)
        else:
            rng = np.random.default_rng(seed)
            out = rrt.grow(self.checker, tree, goal, rng, i_max=params.i_max,
                           alpha=params.alpha,
                           exploitation_probability=params.exploitation_probability,
                           jit=params.jit)
            stats = PlanStats(iterations=out.iterations, tree_size=tree.count,
                              rejections=_rejection_counts(out.rejections), algorithm="rrt",
                              reused=reused)
            reason = (f"goal region not reached within i_max = {params.i_max} iterations "
                      f"(tree of {tree.count} stances; rejected: "
                      f"{_rejection_text(stats.rejections)})")
        stats.time_ms = 1e3 * (clock() - t0)
        if out.goal_vertex >= 0:
            stats.history.append(_milestone(stats.time_ms, out.iterations, tree,
                                            out.goal_vertex))
        return self._result(start, goal, tree, out.goal_vertex, stats, reason)

    def _anytime(self, first_tree: Tree, start: Stance, goal: Goal, seed: int, clock: Clock,
                 reused: int, cap_clock: Clock = CAP_CLOCK) -> PlanResult:
        """Algorithm 1 to a first plan, then weighted A* passes that look for cheaper ones.

        1. Algorithm 1 (``rrt.i_max`` iterations) until the first plan.
        2. Weighted A* passes (``anytime.weights``, decreasing) over the same
           catalogue and checks, each bounded by the cheapest plan so far and all
           together by ``anytime.expansions``. With ``anytime.reuse = "ara"``
           (ARA*) a pass goes on from where the last one stopped: the states it
           expanded stay expanded unless a cheaper way to them turned up, so the
           budget goes to what the lower weight changes (restarting reopened
           every state seen, and re-expanding known ground used up the budget
           before the lower weights ran). A pass that runs out of stances, or
           a plain A* pass that finds a plan, proves the best plan optimal (up to
           the A* state quantum). The passes first use the planar and foothold
           bounds alone; if they have not settled it within
           ``anytime.lattice_after`` expansions, the steps-to-go lattice (costly to
           build, cached per map and goal) joins the heuristic and the passes
           run again.

        Both budgets are counts, so the plan depends on nothing but the map,
        start, goal, seed and configuration; ``anytime.time_cap`` only stops a
        search that would run far longer than any budget should (``stats.capped``),
        and it counts this thread's CPU time (:data:`CAP_CLOCK`), so a loaded host,
        which stretches the wall time, does not change the plan.
        """
        params = self.config.rrt
        any_params = self.config.anytime
        t0 = clock()
        deadline = cap_clock() + any_params.time_cap  # [s] of this thread's CPU time
        history: list[tuple[float, int, int, float]] = []
        rejections = np.zeros(REJECTION_SLOTS, dtype=np.int64)
        rng = np.random.default_rng(seed)
        rrt_first = any_params.first == "rrt"
        pristine = (_copy_tree(first_tree) if reused and not rrt_first
                    else None)  # the carried-over subtree
        iterations, capped = 0, False
        best_tree, best_vertex = first_tree, -1

        def algorithm_1() -> None:
            nonlocal iterations, capped, best_tree, best_vertex
            out = rrt.grow(self.checker, first_tree, goal, rng, i_max=params.i_max,
                           alpha=params.alpha,
                           exploitation_probability=params.exploitation_probability,
                           deadline=deadline, clock=cap_clock, jit=params.jit)
            iterations += out.iterations
            rejections[:] += out.rejections
            capped = capped or out.timed_out
            best_tree, best_vertex = first_tree, out.goal_vertex
            if best_vertex >= 0:
                history.append(_milestone(1e3 * (clock() - t0), iterations, first_tree,
                                          best_vertex))

        if rrt_first:
            algorithm_1()
            pristine = _copy_tree(first_tree) if reused else None
        remaining = any_params.expansions
        proven = False
        yaw0 = float(first_tree.support[0, 3])
        # first without the lattice (cheap to build, enough on open or stair maps), then,
        # if that did not settle it within lattice_after expansions, with it
        # one search tree and state table for every pass: a later pass reopens what the
        # earlier ones saw (astar_kernels.reopen) instead of starting over
        search_tree = (rrt.root_tree(start, self.grid.extent) if pristine is None
                       else _copy_tree(pristine))
        state = astar.SearchState(search_tree.count)
        for lattice, share in ((False, any_params.lattice_after), (True, remaining)):
            if proven or capped or remaining <= 0 or share <= 0:
                continue
            heuristic = self.cost_to_go(goal, yaw0, lattice, start)
            limit = min(share, remaining)
            for weight in any_params.weights:
                if limit <= 0:
                    break
                bound = None if best_vertex < 0 else float(best_tree.cost[best_vertex])
                found = astar.search(self.checker, search_tree, goal, self.config.astar,
                                     heuristic=heuristic, weight=weight, bound=bound,
                                     max_expansions=limit, deadline=deadline,
                                     clock=cap_clock,
                                     state=state, keep_closed=any_params.reuse == "ara")
                iterations += found.iterations
                remaining -= found.iterations
                limit -= found.iterations
                rejections += found.rejections
                if found.goal_vertex >= 0:
                    best_tree, best_vertex = search_tree, found.goal_vertex
                    history.append(_milestone(1e3 * (clock() - t0), iterations, search_tree,
                                              best_vertex))
                    if weight <= 1.0:
                        proven = True  # plain A*: the cheapest plan
                        break
                elif found.exhausted:
                    proven = best_vertex >= 0  # nothing cheaper than the best exists
                    break
                if found.timed_out:
                    capped = True
                    break
        if not rrt_first and best_vertex < 0 and not capped:
            algorithm_1()  # the passes found no plan within their budget: Algorithm 1's turn
        stats = PlanStats(iterations=iterations, tree_size=best_tree.count,
                          time_ms=1e3 * (clock() - t0),
                          rejections=_rejection_counts(rejections), algorithm="anytime",
                          runs=1, history=history, reused=reused, capped=capped,
                          optimal=proven)
        reason = (f"goal region not reached within i_max = {params.i_max} iterations and "
                  f"{any_params.expansions} A* expansions"
                  + (f" (cut by the {any_params.time_cap} s cap)" if capped else "")
                  + f" (rejected: {_rejection_text(stats.rejections)})")
        return self._result(start, goal, best_tree, best_vertex, stats, reason)

    @staticmethod
    def _start_distance(start: Stance, goal: Goal) -> float:
        mx, my = start.midpoint
        return math.hypot(mx - goal.x, my - goal.y)

    # -- replanning --------------------------------------------------------------------
    def replan(self, previous: PlanResult, steps_done: int, goal: Goal | None = None,
               seed: int = 0, *, algorithm: str | None = None,
               clock: Clock = time.perf_counter, cap_clock: Clock = CAP_CLOCK) -> PlanResult:
        """Plan again from the stance after ``steps_done`` steps of ``previous``, on this map.

        The part of the previous tree below that stance whose steps still satisfy
        R1-R3 on this (updated) map is kept, with heights and apexes re-derived from
        it; if it already reaches ``goal`` (default: the previous goal) the cheapest
        such branch is returned at once, otherwise the search grows from it.
        """
        goal = goal if goal is not None else previous.goal
        start = previous.stance_after(steps_done)
        tree = rrt.root_tree(start, self.grid.extent)
        if previous.ok:
            self._carry_over(previous.tree, previous.vertices[steps_done], tree)
        reused = tree.count - 1
        t0 = clock()
        in_goal = [i for i in range(tree.count)
                   if goal.contains(float(tree.mid_x[i]), float(tree.mid_y[i]))]
        if in_goal:
            best = min(in_goal, key=lambda i: (float(tree.cost[i]), i))
            stats = PlanStats(iterations=0, tree_size=tree.count,
                              time_ms=1e3 * (clock() - t0),
                              algorithm=algorithm or self.config.algorithm, reused=reused)
            stats.history.append(_milestone(stats.time_ms, 0, tree, best))
            return self._result(start, goal, tree, best, stats, "")
        return self._plan_from(tree, start, goal, seed, algorithm or self.config.algorithm,
                               clock, reused, cap_clock)

    def _carry_over(self, old: Tree, old_root: int, tree: Tree) -> None:
        """Copy into ``tree`` (holding only the root) the still-valid subtree of ``old_root``."""
        new_index = np.full(old.count, -1, dtype=np.int64)
        new_index[old_root] = 0
        # children are always added after their parent: one pass in index order
        for i in range(old_root + 1, old.count):
            parent = new_index[old.parent[i]]
            if parent < 0:
                continue
            support = tree.support[parent]
            target = old.support[i]
            support_left = bool(tree.support_left[parent])
            code, z, apex = self.checker.check(support, tree.swing[parent], float(target[0]),
                                               float(target[1]), float(target[3]), support_left)
            if code != CODE_OK:
                continue
            cost = tree.cost[parent] + self.checker.step_cost(
                support, tree.swing[parent], support_left, target[0], target[1], z, target[3])
            new_index[i] = tree.add(np.array([target[0], target[1], z, target[3]]),
                                    support.copy(), not support_left, int(parent), apex, cost)

    def check_footsteps(self, start: Stance, footsteps: list[Footstep],
                        z_tolerance: float = 1e-6, unknown_breaks: bool = True) -> int:
        """Index of the first footstep that breaks R1-R3 (or the capability), or -1.

        The planner daemon calls this when the map changes, to decide whether to
        replan under the remaining steps. A footstep whose height on this map
        differs from its planned one by more than ``z_tolerance`` [m] breaks them too;
        one over cells now unknown does only with ``unknown_breaks`` (unknown is not
        an obstacle seen: the daemon's stop asks for one).
        """
        feet = {"left": start.left.as_array(), "right": start.right.as_array()}
        for j, step in enumerate(footsteps):
            other = "right" if step.side == "left" else "left"
            code, z, apex = self.checker.check(feet[other], feet[step.side], step.x, step.y,
                                               step.yaw, other == "left")
            if code == CODE_UNKNOWN and not unknown_breaks:
                pass  # the planned height and apex stand
            elif code != CODE_OK or abs(z - step.z) > z_tolerance or apex > step.swing_height:
                return j
            feet[step.side] = step.pose.copy()
        return -1


def _milestone(time_ms: float, work: int, tree: Tree, vertex: int
               ) -> tuple[float, int, int, float]:
    """A ``PlanStats.history`` entry: (time [ms], work done, steps, cost) of a plan found."""
    return (time_ms, int(work), int(tree.depth[vertex]), float(tree.cost[vertex]))


def _bound_key(goal: Goal, yaw0: float) -> tuple[float, ...]:
    return (goal.x, goal.y, goal.radius, round(float(wrap_angle(yaw0)), 9))


def _copy_tree(tree: Tree) -> Tree:
    return copy.deepcopy(tree)


def plan_footsteps(grid: GridMap, start: Stance, goal: Goal,
                   config: PlannerConfig | None = None, seed: int = 0,
                   capability: Capability | None = None) -> PlanResult:
    """One-shot helper: ``Planner(grid, config, capability).plan(start, goal, seed)``."""
    return Planner(grid, config, capability).plan(start, goal, seed)
