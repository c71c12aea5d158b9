"""Algorithm 1's tree growth, compiled: sample, nearest vertex, random primitive, R1-R3, step cost.

The same steps as the readable Python loop in ``runtime.planning.rrt.grow``
(same random draws, same result per seed). The nearest vertex (eq. 3.1) is
found through the tree's bucket index (:func:`nearest_vertex_indexed`; the
plain scan :func:`nearest_vertex` is its reference).

:func:`grow_tree` takes its inputs as a few records, as the A* kernels do:

- ``terrain`` and ``feas``: the map, swing basis and R1-R3 scalars
  (``feasibility_kernels``; ``feasibility.StepChecker.terrain`` / ``.feas``);
- ``tree``: the arrays of a ``model.Tree`` (``Tree.arrays()``), grown in place;
- ``search``: float64 [SEARCH_SIZE] (layout ``S_*``): the sampling extent, the
  goal circle, alpha and the exploitation probability;
- ``primitives``: (offsets for a right support, offsets for a left support) [n, 3].
"""

from __future__ import annotations

import math

import numpy as np

from runtime.angles import wrap_angle
from runtime.jit import njit
from runtime.planning.feasibility_kernels import (
    F_OX,
    F_OY,
    F_RES,
)
from runtime.planning.step_cost import step_cost
from runtime.planning.tree_kernels import FEASIBLE, add_vertex, check_step

GROW_GOAL = 0  # a new vertex's midpoint is in the goal region
GROW_LIMIT = 1  # the iteration limit (or the chunk end) was reached
GROW_FULL = 2  # the tree arrays are full: grow them and call again

# search vector layout
S_X_MIN, S_X_MAX, S_Y_MIN, S_Y_MAX, S_GOAL_X, S_GOAL_Y, S_GOAL_RADIUS = range(7)
S_ALPHA, S_EXPLOITATION = 7, 8
SEARCH_SIZE = 9


@njit
def _gamma(mid_x: np.ndarray, mid_y: np.ndarray, mid_z: np.ndarray, heading: np.ndarray,
           i: int, px: float, py: float, pz: float, alpha: float, best: float) -> float:
    """gamma(v_i, p), or +inf as soon as the distance alone exceeds ``best``."""
    dx = px - mid_x[i]
    dy = py - mid_y[i]
    dz = 0.0 if math.isnan(pz) else pz - mid_z[i]
    d2 = dx * dx + dy * dy + dz * dz
    if d2 > best * best:
        return math.inf  # gamma >= d: cannot win, skip the sqrt and atan2 (exact pruning)
    d = math.sqrt(d2)
    theta = abs(wrap_angle(math.atan2(dy, dx) - heading[i])) if d > 0.0 else 0.0
    return d + alpha * theta


@njit
def nearest_vertex(mid_x: np.ndarray, mid_y: np.ndarray, mid_z: np.ndarray,
                   heading: np.ndarray, active: np.ndarray, count: int, px: float, py: float,
                   pz: float, alpha: float) -> int:
    """Index of the active vertex minimising gamma = d(m, p) + alpha |theta_p| (eq. 3.1).

    A plain scan (reference for :func:`nearest_vertex_indexed`); ``pz`` NaN (a
    sample over unknown terrain) measures the distance in the plane. Ties go to
    the lowest index.
    """
    best = math.inf
    arg = -1
    for i in range(count):
        if active[i]:
            gamma = _gamma(mid_x, mid_y, mid_z, heading, i, px, py, pz, alpha, best)
            if gamma < best or (gamma == best and i < arg):
                best = gamma
                arg = i
    return arg


@njit
def nearest_vertex_indexed(mid_x: np.ndarray, mid_y: np.ndarray, mid_z: np.ndarray,
                           heading: np.ndarray, active: np.ndarray, bucket_head: np.ndarray,
                           bucket_next: np.ndarray, geometry: np.ndarray, ny: int, nx: int,
                           px: float, py: float, pz: float, alpha: float) -> int:
    """Same answer as :func:`nearest_vertex`, visiting only buckets near ``p``.

    Midpoints sit in a bucket grid (origin ``geometry[:2]``, cell ``geometry[2]``).
    Buckets are visited in square rings around p; ring r is at least (r - 1) cells
    from p, and gamma >= d, so the search stops once that exceeds the best gamma.
    """
    x0 = geometry[0]
    y0 = geometry[1]
    cell = geometry[2]
    cx = int(math.floor((px - x0) / cell))
    cy = int(math.floor((py - y0) / cell))
    r_cover = max(abs(cx), abs(cx - (nx - 1)), abs(cy), abs(cy - (ny - 1)))
    best = math.inf
    arg = -1
    for r in range(r_cover + 1):
        if r >= 1 and (r - 1) * cell > best:
            break
        for iy in range(cy - r, cy + r + 1):
            if iy < 0 or iy >= ny:
                continue
            edge_row = iy == cy - r or iy == cy + r
            step = 1 if edge_row else 2 * r
            ix = cx - r
            while ix <= cx + r:
                # distance from p to this bucket's rectangle bounds every gamma in it
                gap_x = max(x0 + ix * cell - px, px - (x0 + (ix + 1) * cell), 0.0)
                gap_y = max(y0 + iy * cell - py, py - (y0 + (iy + 1) * cell), 0.0)
                if 0 <= ix < nx and gap_x * gap_x + gap_y * gap_y <= best * best:
                    i = bucket_head[iy * nx + ix]
                    while i >= 0:
                        if active[i]:
                            gamma = _gamma(mid_x, mid_y, mid_z, heading, i, px, py, pz, alpha,
                                           best)
                            if gamma < best or (gamma == best and i < arg):
                                best = gamma
                                arg = i
                        i = bucket_next[i]
                ix += step
    return arg


@njit
def grow_tree(rng: np.random.Generator, terrain: tuple, feas: np.ndarray, tree: tuple,
              search: np.ndarray, primitives: tuple, weights: np.ndarray, rules: np.ndarray,
              rejections: np.ndarray, i_start: int, i_stop: int,
              count: int) -> tuple[int, int, int, int]:
    """Algorithm 1, iterations ``i_start + 1 .. i_stop``, compiled (same steps as rrt.grow).

    Args:
        rng: The random generator (the only source of randomness).
        terrain: Map and swing basis (module docstring).
        feas: R1-R3 scalars (layout ``feasibility_kernels.F_*``).
        tree: ``Tree.arrays()``; vertices ``count ..`` are written.
        search: Extent, goal, alpha, exploitation probability (layout ``S_*``).
        primitives: Catalogue offsets for a right and for a left support foot.
        weights: Step cost weights (``step_cost``).
        rules: The capability's rules (``runtime.capability``).
        rejections: Counts per rejection code, incremented.
        i_start: Iterations done before this call.
        i_stop: Last iteration of this call.
        count: Vertices in the tree.

    Returns:
        (status GROW_*, last iteration done, vertex count, goal vertex or -1).
    """
    elevation = terrain[0]
    ox = feas[F_OX]
    oy = feas[F_OY]
    res = feas[F_RES]
    support, swing, support_left, cost = tree[0], tree[1], tree[2], tree[6]
    mid_x, mid_y, mid_z, heading, active = tree[7], tree[8], tree[9], tree[10], tree[11]
    bucket_head, bucket_next, geometry, ny, nx = tree[12], tree[13], tree[14], tree[15], tree[16]
    offsets_right_support, offsets_left_support = primitives
    alpha = search[S_ALPHA]
    exploitation_probability = search[S_EXPLOITATION]
    capacity = support.shape[0]
    n_prims = offsets_right_support.shape[0]
    gx = search[S_GOAL_X]
    gy = search[S_GOAL_Y]
    gr = search[S_GOAL_RADIUS]
    i = i_start
    while i < i_stop:
        if count >= capacity:
            return GROW_FULL, i, count, -1
        i += 1
        if rng.random() < exploitation_probability:
            rho = gr * math.sqrt(rng.random())
            phi = 2.0 * math.pi * rng.random()
            px = gx + rho * math.cos(phi)
            py = gy + rho * math.sin(phi)
        else:
            px = search[S_X_MIN] + (search[S_X_MAX] - search[S_X_MIN]) * rng.random()
            py = search[S_Y_MIN] + (search[S_Y_MAX] - search[S_Y_MIN]) * rng.random()
        ix = int(math.floor((px - ox) / res))
        iy = int(math.floor((py - oy) / res))
        pz = math.nan
        if 0 <= ix < elevation.shape[1] and 0 <= iy < elevation.shape[0]:
            pz = elevation[iy, ix]
        near = nearest_vertex_indexed(mid_x, mid_y, mid_z, heading, active, bucket_head,
                                      bucket_next, geometry, ny, nx, px, py, pz, alpha)
        if near < 0:
            return GROW_LIMIT, i, count, -1  # no active vertex
        prim = min(int(rng.random() * n_prims), n_prims - 1)
        sup_left = support_left[near]
        offset = offsets_left_support[prim] if sup_left else offsets_right_support[prim]
        sx = support[near, 0]
        sy = support[near, 1]
        syaw = support[near, 3]
        c = math.cos(syaw)
        s = math.sin(syaw)
        x = sx + c * offset[0] - s * offset[1]
        y = sy + s * offset[0] + c * offset[1]
        yaw = syaw + offset[2]
        slot, z, h = check_step(terrain, feas, rules, support[near], swing[near], sup_left,
                                x, y, yaw)
        if slot != FEASIBLE:
            rejections[slot] += 1
            continue
        mx = 0.5 * (x + sx)
        my = 0.5 * (y + sy)
        dist = math.sqrt((mx - gx) ** 2 + (my - gy) ** 2)
        new = count
        add_vertex(tree, new, x, y, z, yaw, near, h,
                   cost[near] + step_cost(support[near], swing[near], sup_left, x, y, z, yaw,
                                          weights))
        count += 1
        if dist <= gr:
            return GROW_GOAL, i, count, new
    return GROW_LIMIT, i, count, -1
