"""A* over the same catalogue and checks: the fewest-steps reference (and a planner).

States are double-support stances; two stances whose feet agree within
``position_quantum`` / ``yaw_quantum`` are the same state. Every step costs 1;
the heuristic (distance to the goal circle over the largest midpoint advance
per step) is admissible, so the first goal stance popped has the fewest steps
within that discretisation.
"""

from __future__ import annotations

import heapq
import math

import numpy as np

from runtime.planning import kernels
from runtime.planning.config import AstarParams
from runtime.planning.feasibility import StepChecker
from runtime.planning.model import Goal, Tree
from runtime.planning.rrt import GrowthOutcome, steps_lower_bound


def _key(tree: Tree, i: int, pq: float, yq: float) -> tuple[int, ...]:
    sup, swg = tree.support[i], tree.swing[i]
    return (bool(tree.support_left[i]),
            round(sup[0] / pq), round(sup[1] / pq), round(kernels.wrap_angle(sup[3]) / yq),
            round(swg[0] / pq), round(swg[1] / pq), round(kernels.wrap_angle(swg[3]) / yq))


def search(checker: StepChecker, tree: Tree, goal: Goal, params: AstarParams) -> GrowthOutcome:
    """Expand ``tree`` (rooted at the start; every vertex an open state) by A*."""
    pq, yq = params.position_quantum, params.yaw_quantum
    reach = checker.catalogue.max_reach
    rejections = np.zeros(5, dtype=np.int64)
    best_g: dict[tuple[int, ...], int] = {}
    heap: list[tuple[int, int, int]] = []  # (f, -g, vertex): deeper first on ties
    for i in range(tree.count):
        dist = math.hypot(tree.mid_x[i] - goal.x, tree.mid_y[i] - goal.y)
        if dist <= goal.radius:
            return GrowthOutcome(i, 0, rejections)
        g = int(tree.depth[i])
        best_g[_key(tree, i, pq, yq)] = g
        heapq.heappush(heap, (g + steps_lower_bound(dist, goal, reach), -g, i))
    closed: set[tuple[int, ...]] = set()
    expansions = 0
    while heap and expansions < params.max_expansions:
        _, neg_g, near = heapq.heappop(heap)
        g = -neg_g
        key = _key(tree, near, pq, yq)
        if key in closed:
            continue
        closed.add(key)
        expansions += 1
        support = tree.support[near].copy()
        swing = tree.swing[near]
        support_left = bool(tree.support_left[near])
        for offset in checker.offsets(support_left):
            x, y, yaw = checker.place(support, offset)
            code, z, apex = checker.check(support, swing, x, y, yaw)
            if code != kernels.CODE_OK:
                rejections[code - 1] += 1
                continue
            child = tree.add(np.array([x, y, z, yaw]), support, not support_left, near, apex)
            mx, my = tree.mid_x[child], tree.mid_y[child]
            dist = math.hypot(mx - goal.x, my - goal.y)
            if dist <= goal.radius:
                # unit costs and a consistent heuristic: the first goal child found
                # from the cheapest open state has the fewest steps (up to ties)
                return GrowthOutcome(child, expansions, rejections)
            ckey = _key(tree, child, pq, yq)
            if ckey in closed or best_g.get(ckey, math.inf) <= g + 1:
                tree.count -= 1  # drop the duplicate again (it is the last vertex)
                continue
            best_g[ckey] = g + 1
            heapq.heappush(heap, (g + 1 + steps_lower_bound(dist, goal, reach), -(g + 1),
                                  child))
    return GrowthOutcome(-1, expansions, rejections)
