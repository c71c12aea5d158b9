"""The footstep planner facade: one map, one configuration; plan, plan anytime, replan.

Usage::

    planner = Planner(grid, PlannerConfig())
    start = planner.start_stance(0.0, 0.0, 0.0)
    result = planner.plan(start, Goal(1.0, 0.0, 0.10), seed=0)
    result.footsteps  # [Footstep(side, x, y, z, yaw, swing_height, swing), ...]

``config.algorithm`` chooses Algorithm 1 (``rrt``), the anytime variant
(``anytime``: keeps improving the step count until ``anytime.budget``) or the
optimal reference (``astar``).
"""

from __future__ import annotations

import copy
import itertools
import math
import time
from collections.abc import Callable

import numpy as np

from protocol.mapfile import GridMap
from runtime.planning import astar, kernels, rrt
from runtime.planning.config import PlannerConfig
from runtime.planning.feasibility import StepChecker
from runtime.planning.model import Footstep, Goal, PlanResult, PlanStats, Stance, Tree

Clock = Callable[[], float]


def _rejection_counts(counts: np.ndarray) -> dict[str, int]:
    names = (*kernels.CODE_NAMES[1:], "bound")
    return {name: int(n) for name, n in zip(names, counts, strict=True) if n}


def _rejection_text(counts: dict[str, int]) -> str:
    return ", ".join(f"{k} {v}" for k, v in counts.items()) or "none"


class Planner:
    """Footstep planning on one elevation map.

    Attributes:
        grid: The map.
        config: Planner configuration.
        checker: R1-R3 on ``grid`` (shared by every algorithm).
    """

    def __init__(self, grid: GridMap, config: PlannerConfig | None = None) -> None:
        self.grid = grid
        self.config = config if config is not None else PlannerConfig()
        self.checker = StepChecker(grid, self.config)
        self._steps_to_go: dict[tuple[float, ...], astar.StepsToGo] = {}

    def steps_to_go(self, goal: Goal, yaw0: float) -> astar.StepsToGo:
        """The A* heuristic for ``goal`` on this map (built once, then cached)."""
        key = _bound_key(goal, yaw0)
        if key not in self._steps_to_go:
            self._steps_to_go[key] = astar.StepsToGo(self.checker, goal, yaw0)
        return self._steps_to_go[key]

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
                x=float(end[0]), y=float(end[1]), z=float(end[2]), yaw=float(end[3]),
                swing_height=apex,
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
             algorithm: str | None = None, clock: Clock = time.perf_counter) -> PlanResult:
        """Plan from the double-support ``start`` to ``goal`` (deterministic per seed)."""
        return self._plan_from(rrt.root_tree(start, self.grid.extent), start, goal, seed,
                               algorithm or self.config.algorithm, clock, reused=0)

    def _plan_from(self, tree: Tree, start: Stance, goal: Goal, seed: int, algorithm: str,
                   clock: Clock, reused: int) -> PlanResult:
        t0 = clock()
        params = self.config.rrt
        if algorithm == "astar":
            out = astar.search(self.checker, tree, goal, self.config.astar,
                               heuristic=self.steps_to_go(goal, float(tree.support[0, 3])))
            stats = PlanStats(iterations=out.iterations, tree_size=tree.count,
                              rejections=_rejection_counts(out.rejections), algorithm="astar",
                              reused=reused)
            reason = (f"no stance in the goal region is reachable ({out.iterations} "
                      f"expansions, limit {self.config.astar.max_expansions}; rejected: "
                      f"{_rejection_text(stats.rejections)})")
        elif algorithm == "anytime":
            return self._anytime(tree, start, goal, seed, clock, reused)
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
            stats.history.append((stats.time_ms, int(tree.depth[out.goal_vertex])))
        return self._result(start, goal, tree, out.goal_vertex, stats, reason)

    def _anytime(self, first_tree: Tree, start: Stance, goal: Goal, seed: int, clock: Clock,
                 reused: int) -> PlanResult:
        """Algorithm 1, then branch and bound on the step count until the budget ends.

        1. Algorithm 1 until the first plan (D steps).
        2. The A* steps-to-go lattice (cached per map and goal) becomes the lower
           bound; weighted A* passes (``anytime.weights``, decreasing) look for
           plans shorter than the best so far. A pass that runs out of stances, or
           a plain A* pass, proves the plan optimal (up to the A* state quantum).
        3. Algorithm 1 again, with branch and bound: the same tree keeps growing,
           every vertex that cannot lead to fewer than D steps (depth + bound >= D)
           retired from the nearest-vertex search and new ones refused; a tree
           that stalls for ``anytime.stall_iterations`` is replaced by a fresh one.
        """
        params = self.config.rrt
        any_params = self.config.anytime
        reach = self.checker.catalogue.max_reach
        t0 = clock()
        deadline = t0 + any_params.budget
        best_tree: Tree | None = None
        best_vertex = -1
        best_steps: int | None = None
        history: list[tuple[float, int]] = []
        iterations = 0
        rejections = np.zeros(5, dtype=np.int64)
        runs = 1
        attempt = 0
        tree = first_tree
        pristine = _copy_tree(first_tree) if reused else None  # later trees restart from it
        optimal = rrt.steps_lower_bound(self._start_distance(start, goal), goal, reach)
        lattice = rrt.NO_LATTICE
        while runs <= any_params.max_runs and (attempt == 0 or clock() < deadline):
            if (best_steps is not None and lattice is rrt.NO_LATTICE and any_params.lattice_bound
                    and self._lattice_affordable(goal, float(first_tree.support[0, 3]),
                                                 deadline - clock())):
                # after the first plan: the steps-to-go lattice bounds everything that
                # follows; weighted A* passes (weights decreasing) look for shorter plans
                bound_model = self.steps_to_go(goal, float(first_tree.support[0, 3]))
                lattice = bound_model.lattice.arrays()
                proven = False
                for weight in any_params.weights:
                    if clock() >= deadline:
                        break
                    search_tree = (rrt.root_tree(start, self.grid.extent) if pristine is None
                                   else _copy_tree(pristine))
                    out = astar.search(self.checker, search_tree, goal, self.config.astar,
                                       heuristic=bound_model, weight=weight, bound=best_steps,
                                       deadline=deadline, clock=clock)
                    iterations += out.iterations
                    rejections += out.rejections
                    if out.goal_vertex >= 0:
                        best_tree, best_vertex = search_tree, out.goal_vertex
                        best_steps = int(search_tree.depth[out.goal_vertex])
                        history.append((1e3 * (clock() - t0), best_steps))
                    elif not out.timed_out and out.iterations < self.config.astar.max_expansions:
                        proven = True  # nothing shorter exists (up to the state quantum)
                        break
                    if weight <= 1.0 and out.goal_vertex >= 0:
                        proven = True  # plain A*: optimal
                        break
                if proven or clock() >= deadline:
                    break
                root = bound_model(tree.support[0], bool(tree.support_left[0]),
                                   self._start_distance(start, goal))
                optimal = max(optimal, root if root is not None else optimal)
                if best_steps <= optimal or not _retire(tree, goal, reach, best_steps,
                                                        lattice):
                    break
                continue
            limit = params.i_max if best_steps is None else any_params.stall_iterations
            rng = np.random.default_rng([seed, attempt])
            attempt += 1
            out = rrt.grow(self.checker, tree, goal, rng, i_max=limit, alpha=params.alpha,
                           exploitation_probability=params.exploitation_probability,
                           bound=best_steps, deadline=deadline, clock=clock, jit=params.jit,
                           lattice=lattice)
            iterations += out.iterations
            rejections += out.rejections
            if out.goal_vertex >= 0:  # the bound admits only improvements
                best_tree, best_vertex = tree, out.goal_vertex
                best_steps = int(tree.depth[out.goal_vertex])
                history.append((1e3 * (clock() - t0), best_steps))
                if best_steps <= optimal or not _retire(tree, goal, reach, best_steps, lattice):
                    break  # provably optimal: nothing left to improve
                continue
            if out.timed_out:
                break
            tree = (rrt.root_tree(start, self.grid.extent) if pristine is None
                    else _copy_tree(pristine))
            runs += 1
        stats = PlanStats(iterations=iterations,
                          tree_size=(best_tree or tree).count,
                          time_ms=1e3 * (clock() - t0),
                          rejections=_rejection_counts(rejections), algorithm="anytime",
                          runs=runs, history=history, reused=reused)
        reason = (f"goal region not reached in {runs} trees within "
                  f"{any_params.budget} s (rejected: {_rejection_text(stats.rejections)})")
        return self._result(start, goal, best_tree or tree, best_vertex, stats, reason)

    def _lattice_affordable(self, goal: Goal, yaw0: float, remaining: float) -> bool:
        """Whether the steps-to-go lattice is cached or can be built in half the time left."""
        return _bound_key(goal, yaw0) in self._steps_to_go or (
            astar.LatticeBound.estimated_seconds(self.checker) < 0.5 * remaining)

    @staticmethod
    def _start_distance(start: Stance, goal: Goal) -> float:
        mx, my = start.midpoint
        return math.hypot(mx - goal.x, my - goal.y)

    # -- replanning --------------------------------------------------------------------
    def replan(self, previous: PlanResult, steps_done: int, goal: Goal | None = None,
               seed: int = 0, *, algorithm: str | None = None,
               clock: Clock = time.perf_counter) -> PlanResult:
        """Plan again from the stance after ``steps_done`` steps of ``previous``, on this map.

        The part of the previous tree below that stance whose steps still satisfy
        R1-R3 on this (updated) map is kept, with heights and apexes re-derived from
        it; if it already reaches ``goal`` (default: the previous goal) the shortest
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
            best = min(in_goal, key=lambda i: int(tree.depth[i]))
            stats = PlanStats(iterations=0, tree_size=tree.count,
                              time_ms=1e3 * (clock() - t0),
                              algorithm=algorithm or self.config.algorithm, reused=reused)
            stats.history.append((stats.time_ms, int(tree.depth[best])))
            return self._result(start, goal, tree, best, stats, "")
        return self._plan_from(tree, start, goal, seed, algorithm or self.config.algorithm,
                               clock, reused)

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
            code, z, apex = self.checker.check(support, tree.swing[parent], float(target[0]),
                                               float(target[1]), float(target[3]))
            if code != kernels.CODE_OK:
                continue
            new_index[i] = tree.add(np.array([target[0], target[1], z, target[3]]),
                                    support.copy(), not bool(tree.support_left[parent]),
                                    int(parent), apex)

    def check_footsteps(self, start: Stance, footsteps: list[Footstep]) -> int:
        """Index of the first footstep that breaks R1-R3 on this map, or -1 if all hold.

        The planner daemon calls this when the map changes, to decide whether to
        replan under the remaining steps.
        """
        feet = {"left": start.left.as_array(), "right": start.right.as_array()}
        for j, step in enumerate(footsteps):
            other = "right" if step.side == "left" else "left"
            code, z, apex = self.checker.check(feet[other], feet[step.side], step.x, step.y,
                                               step.yaw)
            if code != kernels.CODE_OK or abs(z - step.z) > 1e-6 or apex > step.swing_height:
                return j
            feet[step.side] = step.pose.as_array()
        return -1


def _bound_key(goal: Goal, yaw0: float) -> tuple[float, ...]:
    return (goal.x, goal.y, goal.radius, round(float(kernels.wrap_angle(yaw0)), 9))


def _retire(tree: Tree, goal: Goal, reach: float, bound: int,
            lattice: tuple[np.ndarray, np.ndarray]) -> bool:
    """Take vertices that cannot reach the goal in < ``bound`` steps out of the search.

    Returns whether any vertex is left to grow from.
    """
    n = tree.count
    gap = np.hypot(tree.mid_x[:n] - goal.x, tree.mid_y[:n] - goal.y) - goal.radius
    lower = np.where(gap > 0.0, np.ceil(gap / reach - 1e-9), 0.0)
    level, geometry = lattice
    if geometry[5] > 0.0:
        support = tree.support[:n]
        k = (support[:, 3] - geometry[3]) / geometry[4]
        bins = np.floor(k + 0.5)
        ix = np.floor((support[:, 0] - geometry[0]) / geometry[2]).astype(np.int64)
        iy = np.floor((support[:, 1] - geometry[1]) / geometry[2]).astype(np.int64)
        known = ((np.abs(k - bins) <= 1e-6) & (ix >= 0) & (iy >= 0)
                 & (iy < level.shape[2]) & (ix < level.shape[3]))
        side = tree.support_left[:n].astype(np.int64)
        steps = level[side[known], bins[known].astype(np.int64) % level.shape[1], iy[known],
                      ix[known]]
        lower[known] = np.maximum(lower[known], np.where(steps < 0, np.inf, steps))
    tree.active[:n] &= tree.depth[:n] + lower < bound
    return bool(tree.active[:n].any())


def _copy_tree(tree: Tree) -> Tree:
    return copy.deepcopy(tree)


def plan_footsteps(grid: GridMap, start: Stance, goal: Goal,
                   config: PlannerConfig | None = None, seed: int = 0) -> PlanResult:
    """One-shot helper: ``Planner(grid, config).plan(start, goal, seed)``."""
    return Planner(grid, config).plan(start, goal, seed)
