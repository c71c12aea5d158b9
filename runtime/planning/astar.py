"""A* over the same catalogue and checks: the fewest-steps reference (and a planner).

States are double-support stances; two stances whose feet agree within
``position_quantum`` / ``yaw_quantum`` are the same state. Every step costs 1.
The heuristic is the larger of two admissible bounds on the remaining steps:

- planar: one step moves the feet midpoint by at most one catalogue reach;
- footholds: each step puts down one foothold within one reach and dz_max of
  the previous one, so the hop count (breadth-first over map blocks that can
  hold a foothold centre) from the support foot to the goal bounds the steps.

So the first goal stance found has the fewest steps (up to the state quantum).
"""

from __future__ import annotations

import heapq
import math

import numpy as np
from scipy import ndimage

from runtime.planning import kernels
from runtime.planning.config import AstarParams
from runtime.planning.feasibility import StepChecker
from runtime.planning.model import Goal, Tree
from runtime.planning.rrt import GrowthOutcome, steps_lower_bound

NO_NODE = -2  # block that cannot hold a foothold centre
UNREACHABLE = -1  # block whose footholds cannot chain to the goal


class FootholdBound:
    """Hop lower bound on the steps left, per map block (see the module docstring)."""

    def __init__(self, checker: StepChecker, goal: Goal) -> None:
        res = checker.res
        elevation = checker.elevation
        feas = checker.config.feasibility
        # a foot centred anywhere in a cell covers every cell whose centre is within
        # rho of that cell's centre: if those differ by more than the R2 band, no
        # foothold centre lies in the cell
        rho = checker.half_width - res * math.sqrt(0.5)
        r_cells = max(0, math.floor(rho / res))
        yy, xx = np.mgrid[-r_cells:r_cells + 1, -r_cells:r_cells + 1]
        disk = (xx * xx + yy * yy) * res * res <= rho * rho + 1e-12
        unknown = ~np.isfinite(elevation)
        hi = ndimage.maximum_filter(np.where(unknown, np.inf, elevation), footprint=disk,
                                    mode="constant", cval=np.inf)
        lo = ndimage.minimum_filter(np.where(unknown, -np.inf, elevation), footprint=disk,
                                    mode="constant", cval=-np.inf)
        valid = np.isfinite(hi) & np.isfinite(lo) & (hi - lo <= 2.0 * feas.flatness_tolerance
                                                     + 1e-9)
        # blocks no wider than the invalid band around a height edge (2 rho), so a
        # block never holds footholds of two levels that the band separates
        self.block = max(1, min(8, math.floor(2.0 * rho / res)))
        b = self.block
        ny, nx = elevation.shape
        nby, nbx = -(-ny // b), -(-nx // b)
        pad_valid = np.zeros((nby * b, nbx * b), dtype=bool)
        pad_valid[:ny, :nx] = valid
        pad_z = np.zeros((nby * b, nbx * b))
        pad_z[:ny, :nx] = np.where(valid, elevation, 0.0)
        tiles_valid = pad_valid.reshape(nby, b, nbx, b)
        tiles_z = pad_z.reshape(nby, b, nbx, b)
        node_lo = np.where(tiles_valid, tiles_z, np.inf).min(axis=(1, 3))
        node_hi = np.where(tiles_valid, tiles_z, -np.inf).max(axis=(1, 3))
        has = tiles_valid.any(axis=(1, 3))
        by, bx = np.nonzero(has)
        size = b * res
        cx = checker.ox + (bx + 0.5) * size
        cy = checker.oy + (by + 0.5) * size
        diag = size * math.sqrt(2.0)
        reach = checker.catalogue.max_reach
        # the last foothold is within reach / 2 of the midpoint, so within r + reach / 2
        near_goal = np.hypot(cx - goal.x, cy - goal.y) <= goal.radius + 0.5 * reach + 0.5 * diag
        hops = kernels.foothold_hops(node_lo[by, bx], node_hi[by, bx], cx, cy,
                                     np.nonzero(near_goal)[0].astype(np.int64), reach + diag,
                                     feas.dz_max)
        self.hops = np.full((nby, nbx), NO_NODE, dtype=np.int64)
        self.hops[by, bx] = np.where(hops >= 0, hops, UNREACHABLE)
        self.ox, self.oy, self.size = checker.ox, checker.oy, size

    def steps(self, x: float, y: float) -> int | None:
        """Lower bound on the steps once the support foot is at (x, y).

        None when no foothold chain links (x, y) to the goal (no plan from there);
        0 where the bound knows nothing (off the blocks).
        """
        bx = math.floor((x - self.ox) / self.size)
        by = math.floor((y - self.oy) / self.size)
        ny, nx = self.hops.shape
        if 0 <= bx < nx and 0 <= by < ny:
            hops = int(self.hops[by, bx])
            if hops == UNREACHABLE:
                return None
            return max(0, hops)
        return 0


def _key(support: np.ndarray, swing: np.ndarray, support_left: bool, pq: float,
         yq: float) -> tuple[int, ...]:
    return (support_left,
            round(support[0] / pq), round(support[1] / pq),
            round(kernels.wrap_angle(support[3]) / yq),
            round(swing[0] / pq), round(swing[1] / pq), round(kernels.wrap_angle(swing[3]) / yq))


def search(checker: StepChecker, tree: Tree, goal: Goal, params: AstarParams) -> GrowthOutcome:
    """Expand ``tree`` (rooted at the start; every vertex an open state) by A*."""
    pq, yq = params.position_quantum, params.yaw_quantum
    reach = checker.catalogue.max_reach
    bound = FootholdBound(checker, goal)
    rejections = np.zeros(5, dtype=np.int64)
    best_g: dict[tuple[int, ...], int] = {}
    heap: list[tuple[int, int, int]] = []  # (f, -g, vertex): deeper first on ties

    def heuristic(x: float, y: float, dist: float) -> int | None:
        hops = bound.steps(x, y)
        return None if hops is None else max(steps_lower_bound(dist, goal, reach), hops)

    for i in range(tree.count):
        dist = math.hypot(tree.mid_x[i] - goal.x, tree.mid_y[i] - goal.y)
        if dist <= goal.radius:
            return GrowthOutcome(i, 0, rejections)
        g = int(tree.depth[i])
        best_g[_key(tree.support[i], tree.swing[i], bool(tree.support_left[i]), pq, yq)] = g
        h = heuristic(float(tree.support[i, 0]), float(tree.support[i, 1]), dist)
        if h is not None:
            heapq.heappush(heap, (g + h, -g, i))
    closed: set[tuple[int, ...]] = set()
    expansions = 0
    while heap and expansions < params.max_expansions:
        _, neg_g, near = heapq.heappop(heap)
        g = -neg_g
        support = tree.support[near].copy()
        swing = tree.swing[near].copy()
        support_left = bool(tree.support_left[near])
        key = _key(support, swing, support_left, pq, yq)
        if key in closed:
            continue
        closed.add(key)
        expansions += 1
        results = kernels.check_batch(checker.elevation, checker.ox, checker.oy, checker.res,
                                      support, swing, checker.offsets(support_left),
                                      checker.half_length, checker.half_width,
                                      *checker.kernel_args)
        for code, x, y, z, yaw, apex in results:
            if code != kernels.CODE_OK:
                rejections[int(code) - 1] += 1
                continue
            mx, my = 0.5 * (x + support[0]), 0.5 * (y + support[1])
            dist = math.hypot(mx - goal.x, my - goal.y)
            pose = np.array([x, y, z, yaw])
            if dist <= goal.radius:
                # unit costs, admissible heuristic >= 1 off the goal: the first goal
                # child of the cheapest open state has the fewest steps
                child = tree.add(pose, support, not support_left, near, float(apex))
                return GrowthOutcome(child, expansions, rejections)
            ckey = _key(pose, support, not support_left, pq, yq)
            if ckey in closed or best_g.get(ckey, math.inf) <= g + 1:
                continue
            h = heuristic(x, y, dist)
            if h is None:
                rejections[4] += 1
                continue
            best_g[ckey] = g + 1
            child = tree.add(pose, support, not support_left, near, float(apex))
            heapq.heappush(heap, (g + 1 + h, -(g + 1), child))
    return GrowthOutcome(-1, expansions, rejections)
