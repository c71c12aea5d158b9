"""Thesis Algorithm 1: RRT over double-support stances.

Each iteration samples p_rand (exploration: uniform over the map, z from the
map; exploitation: uniform in the goal circle), picks the vertex nearest by
gamma = d(m, p) + alpha |theta_p|, draws one primitive at random relative to
its support foot, and, if R1-R3 hold, adds v_new = (f_cand, f_sup_near) as a
child. It stops when the new midpoint is in the goal region or at i_max.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from runtime.planning import rrt_kernels
from runtime.planning.feasibility import StepChecker
from runtime.planning.feasibility_kernels import CODE_OK, REJECTION_SLOTS
from runtime.planning.model import Goal, Stance, Tree

Clock = Callable[[], float]


@dataclass
class GrowthOutcome:
    """What one call to :func:`grow` did."""

    goal_vertex: int  # -1 when the goal was not reached
    iterations: int
    rejections: np.ndarray  # [REJECTION_SLOTS] counts by kernels.CODE_*; last = the bound
    timed_out: bool = False  # stopped by the wall-clock cap
    exhausted: bool = False  # a search ran out of open stances (nothing under its bound)
    lower_bound: float = 0.0  # A*, weight 1, stopped early: no plan is cheaper than this


def root_tree(stance: Stance, bounds: tuple[float, float, float, float],
              capacity: int = 1024) -> Tree:
    """A tree with the single vertex v_ini = (f_sup, f_swg) of ``stance``.

    ``bounds`` (x_min, x_max, y_min, y_max) [m] must hold every midpoint (the map
    extent does: feet stand on map cells) for the bucketed nearest-vertex search.
    """
    tree = Tree(capacity, bounds)
    left, right = stance.left.as_array(), stance.right.as_array()
    if stance.support == "left":
        tree.add(left, right, True, -1, math.nan)
    else:
        tree.add(right, left, False, -1, math.nan)
    return tree


def steps_lower_bound(distance: float, goal: Goal, reach: float) -> int:
    """Admissible lower bound on the steps for a midpoint ``distance`` [m] from the goal centre.

    One step moves the midpoint by half the swing foot's displacement, at most
    one catalogue reach (the swing starts at most one reach behind the support).
    """
    gap = distance - goal.radius
    return 0 if gap <= 0.0 else math.ceil(gap / reach - 1e-9)


def grow(checker: StepChecker, tree: Tree, goal: Goal, rng: np.random.Generator, *,
         i_max: int, alpha: float, exploitation_probability: float,
         deadline: float | None = None, clock: Clock | None = None,
         jit: bool = True) -> GrowthOutcome:
    """Run Algorithm 1's loop on ``tree`` until a vertex's midpoint is in ``goal`` or i_max.

    Args:
        checker: R1-R3 on the map.
        tree: Tree to extend (rooted at the start stance, or a replanning subtree).
        goal: Goal region.
        rng: Random generator (the only source of randomness).
        i_max: Iteration limit (the budget: the result depends on nothing else).
        alpha: Weight of the heading term of gamma [m/rad].
        exploitation_probability: Share of samples drawn from the goal region.
        deadline: Safety cap: stop (timed_out) once ``clock()`` passes it.
        clock: Time source [s] for ``deadline``.
        jit: Run the compiled loop (``rrt_kernels.grow_tree``); False runs the same
            steps in Python below (the readable reference; same result per seed).
    """
    if jit:
        return _grow_compiled(checker, tree, goal, rng, i_max, alpha, exploitation_probability,
                              deadline, clock)
    x_min, x_max, y_min, y_max = checker.grid.extent
    offsets = (checker.offsets(False), checker.offsets(True))
    n_prims = offsets[0].shape[0]
    rejections = np.zeros(REJECTION_SLOTS, dtype=np.int64)
    gx, gy, gr = goal.x, goal.y, goal.radius
    for i in range(1, i_max + 1):
        if deadline is not None and clock is not None and i % CHUNK == 0 and clock() > deadline:
            return GrowthOutcome(-1, i - 1, rejections, timed_out=True)
        # line 5: p_rand by exploitation (goal region) or exploration (whole map)
        if rng.random() < exploitation_probability:
            rho = gr * math.sqrt(rng.random())
            phi = 2.0 * math.pi * rng.random()
            px, py = gx + rho * math.cos(phi), gy + rho * math.sin(phi)
        else:
            px = x_min + (x_max - x_min) * rng.random()
            py = y_min + (y_max - y_min) * rng.random()
        pz = checker.height_at(px, py)
        # line 6: nearest vertex by gamma
        near = rrt_kernels.nearest_vertex_indexed(
            tree.mid_x, tree.mid_y, tree.mid_z, tree.heading, tree.active, tree.bucket_head,
            tree.bucket_next, tree.index_geometry, *tree.index_shape, px, py, pz, alpha)
        if near < 0:
            return GrowthOutcome(-1, i, rejections)  # no active vertex
        # line 7: a random primitive relative to the support foot (mirrored for the left)
        prim = min(int(rng.random() * n_prims), n_prims - 1)
        support = tree.support[near]
        swing = tree.swing[near]
        support_left = bool(tree.support_left[near])
        x, y, yaw = checker.place(support, offsets[1 if support_left else 0][prim])
        # lines 8-14: R1-R2, then R3 with the apex raised from h_min to h_max; and what
        # the gait can walk (runtime.capability)
        code, z, apex = checker.check(support, swing, x, y, yaw, support_left)
        if code != CODE_OK:
            rejections[code - 1] += 1
            continue
        mx, my = 0.5 * (x + support[0]), 0.5 * (y + support[1])
        dist = math.sqrt((mx - gx) ** 2 + (my - gy) ** 2)
        # lines 15-17: v_new = (f_cand, f_sup_near), child of v_near
        cost = tree.cost[near] + checker.step_cost(support, swing, support_left, x, y, z, yaw)
        new = tree.add(np.array([x, y, z, yaw]), support.copy(), not support_left, near, apex,
                       cost)
        if dist <= gr:  # line 18
            return GrowthOutcome(new, i, rejections)
    return GrowthOutcome(-1, i_max, rejections)


CHUNK = 256  # [iterations] between checks of the wall-clock cap


def _grow_compiled(checker: StepChecker, tree: Tree, goal: Goal, rng: np.random.Generator,
                   i_max: int, alpha: float, exploitation_probability: float,
                   deadline: float | None, clock: Clock | None) -> GrowthOutcome:
    search = np.zeros(rrt_kernels.SEARCH_SIZE)
    search[[rrt_kernels.S_X_MIN, rrt_kernels.S_X_MAX, rrt_kernels.S_Y_MIN,
            rrt_kernels.S_Y_MAX]] = checker.grid.extent
    search[rrt_kernels.S_GOAL_X], search[rrt_kernels.S_GOAL_Y] = goal.x, goal.y
    search[rrt_kernels.S_GOAL_RADIUS] = goal.radius
    search[rrt_kernels.S_ALPHA] = alpha
    search[rrt_kernels.S_EXPLOITATION] = exploitation_probability
    primitives = (checker.offsets(False), checker.offsets(True))
    rejections = np.zeros(REJECTION_SLOTS, dtype=np.int64)
    timed = deadline is not None and clock is not None
    i = 0
    while i < i_max:
        if timed and i > 0 and clock() > deadline:  # type: ignore[misc,operator]
            return GrowthOutcome(-1, i, rejections, timed_out=True)
        stop = min(i_max, i + CHUNK) if timed else i_max
        status, i, count, vertex = rrt_kernels.grow_tree(
            rng, checker.terrain, checker.feas, tree.arrays(), search, primitives,
            checker.weights, checker.rules, rejections, int(i), int(stop), int(tree.count))
        tree.count = count
        if status == rrt_kernels.GROW_GOAL:
            return GrowthOutcome(vertex, i, rejections)
        if status == rrt_kernels.GROW_FULL:
            tree.reserve(2 * tree.capacity)
    return GrowthOutcome(-1, i_max, rejections)
