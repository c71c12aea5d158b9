"""Adding a stance to the search tree, compiled: one helper for both searches.

The RRT (``rrt_kernels.grow_tree``) and A* (``astar_kernels.expand``) grow the
same ``model.Tree`` arrays (``Tree.arrays()``) in place; a new vertex's
midpoint, heading and bucket (the RRT's nearest-vertex index) are derived here
exactly as ``model.Tree.add`` derives them.
"""

from __future__ import annotations

import math

from runtime.jit import njit


@njit
def add_vertex(tree: tuple, new: int, x: float, y: float, z: float, yaw: float, near: int,
               apex: float, cost_to_come: float) -> None:
    """Write vertex ``new``: the swing foot of ``near`` put down at (x, y, z, yaw).

    The caller made sure ``new`` is within the arrays' capacity and counts it.

    Args:
        tree: ``Tree.arrays()``.
        new: Index of the vertex written (the tree's vertex count).
        x: Touch-down x [m].
        y: Touch-down y [m].
        z: Touch-down z [m].
        yaw: Touch-down yaw [rad].
        near: Parent vertex: its support foot stays, its swing foot moves.
        apex: Swing apex h [m] (R3).
        cost_to_come: Cost of the path from the root to ``new``.
    """
    (support, swing, support_left, parent, depth, apex_of, cost, mid_x, mid_y, mid_z, heading,
     active, bucket_head, bucket_next, geometry, ny, nx) = tree
    support[new, 0] = x
    support[new, 1] = y
    support[new, 2] = z
    support[new, 3] = yaw
    for k in range(4):
        swing[new, k] = support[near, k]
    support_left[new] = not support_left[near]
    parent[new] = near
    depth[new] = depth[near] + 1
    apex_of[new] = apex
    cost[new] = cost_to_come
    mx = 0.5 * (x + support[near, 0])
    my = 0.5 * (y + support[near, 1])
    mid_x[new] = mx
    mid_y[new] = my
    mid_z[new] = 0.5 * (z + support[near, 2])
    syaw = support[near, 3]
    heading[new] = math.atan2(math.sin(yaw) + math.sin(syaw), math.cos(yaw) + math.cos(syaw))
    active[new] = True
    bx = min(max(int(math.floor((mx - geometry[0]) / geometry[2])), 0), nx - 1)
    by = min(max(int(math.floor((my - geometry[1]) / geometry[2])), 0), ny - 1)
    bucket_next[new] = bucket_head[by * nx + bx]
    bucket_head[by * nx + bx] = new


__all__ = ["add_vertex"]
