"""Algorithm 1's loop, compiled: sample, nearest vertex, random primitive, R1-R3, step cost.

The same steps as the readable Python loop in ``runtime.planning.rrt.grow``
(same random draws, same result per seed).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from runtime.capability import OK, step_violation
from runtime.planning.kernels import (
    CODE_CAPABILITY,
    CODE_OK,
    check_transition,
    nearest_vertex_indexed,
)
from runtime.planning.step_cost import step_cost

GROW_GOAL = 0  # a new vertex's midpoint is in the goal region
GROW_LIMIT = 1  # the iteration limit (or the chunk end) was reached
GROW_FULL = 2  # the tree arrays are full: grow them and call again


@njit(cache=True, nogil=True)
def grow_tree(rng: np.random.Generator, elevation: np.ndarray, ox: float, oy: float,
              res: float, extent: np.ndarray, goal: np.ndarray, alpha: float,
              exploitation_probability: float, offsets_right_support: np.ndarray,
              offsets_left_support: np.ndarray, i_start: int, i_stop: int,
              half_length: float, half_width: float, flatness_tolerance: float,
              dz_max: float, clearance: float, swing_tolerance: float, unknown_blocks: bool,
              h_min: float, h_max: float, dh: float, blend: np.ndarray,
              level_tolerance: float, c_start: np.ndarray, c_end: np.ndarray,
              c_top: np.ndarray, blocks: np.ndarray, block_cells: int,
              support: np.ndarray, swing: np.ndarray,
              support_left: np.ndarray, parent: np.ndarray, depth: np.ndarray,
              apex: np.ndarray, cost: np.ndarray, mid_x: np.ndarray, mid_y: np.ndarray,
              mid_z: np.ndarray, heading: np.ndarray, active: np.ndarray,
              bucket_head: np.ndarray, bucket_next: np.ndarray, geometry: np.ndarray, ny: int,
              nx: int, count: int, rejections: np.ndarray, weights: np.ndarray,
              rules: np.ndarray) -> tuple[int, int, int, int]:
    """Algorithm 1, iterations ``i_start + 1 .. i_stop``, compiled (same steps as rrt.grow).

    Returns:
        (status GROW_*, last iteration done, vertex count, goal vertex or -1).
    """
    capacity = support.shape[0]
    n_prims = offsets_right_support.shape[0]
    gx = goal[0]
    gy = goal[1]
    gr = goal[2]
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
            px = extent[0] + (extent[1] - extent[0]) * rng.random()
            py = extent[2] + (extent[3] - extent[2]) * rng.random()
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
        if step_violation(support[near], swing[near], sup_left, x, y, math.nan, yaw,
                          rules) != OK:
            rejections[CODE_CAPABILITY - 1] += 1
            continue
        code, z, h = check_transition(elevation, ox, oy, res, support[near, 2], swing[near], x,
                                      y, yaw, half_length, half_width, flatness_tolerance,
                                      dz_max, clearance, swing_tolerance, unknown_blocks, h_min,
                                      h_max, dh, blend, level_tolerance, c_start, c_end,
                                      c_top, blocks,
                                      block_cells)
        if code != CODE_OK:
            rejections[code - 1] += 1
            continue
        if step_violation(support[near], swing[near], sup_left, x, y, z, yaw, rules) != OK:
            rejections[CODE_CAPABILITY - 1] += 1
            continue
        mx = 0.5 * (x + sx)
        my = 0.5 * (y + sy)
        dist = math.sqrt((mx - gx) ** 2 + (my - gy) ** 2)
        new = count
        support[new, 0] = x
        support[new, 1] = y
        support[new, 2] = z
        support[new, 3] = yaw
        for k in range(4):
            swing[new, k] = support[near, k]
        support_left[new] = not sup_left
        parent[new] = near
        depth[new] = depth[near] + 1
        apex[new] = h
        cost[new] = cost[near] + step_cost(support[near], swing[near], sup_left, x, y, z, yaw,
                                           weights)
        mid_x[new] = mx
        mid_y[new] = my
        mid_z[new] = 0.5 * (z + support[near, 2])
        heading[new] = math.atan2(math.sin(yaw) + math.sin(syaw), math.cos(yaw) + math.cos(syaw))
        active[new] = True
        bx = min(max(int(math.floor((mx - geometry[0]) / geometry[2])), 0), nx - 1)
        by = min(max(int(math.floor((my - geometry[1]) / geometry[2])), 0), ny - 1)
        bucket_next[new] = bucket_head[by * nx + bx]
        bucket_head[by * nx + bx] = new
        count += 1
        if dist <= gr:
            return GROW_GOAL, i, count, new
    return GROW_LIMIT, i, count, -1
