"""The search trees' shared kernels: checking a candidate footstep, adding a stance.

The RRT (``rrt_kernels.grow_tree``) and A* (``astar_kernels.expand``) grow the
same ``model.Tree`` arrays (``Tree.arrays()``) in place; a new vertex's
midpoint, heading and bucket (the RRT's nearest-vertex index) are derived here
exactly as ``model.Tree.add`` derives them.
"""

from __future__ import annotations

import math

import numpy as np

from runtime.capability import OK, step_violation
from runtime.jit import njit
from runtime.planning.feasibility_kernels import (
    CODE_BODY,
    CODE_CAPABILITY,
    CODE_OK,
    body_clear,
    check_packed,
)

FEASIBLE = -1  # check_step's slot for a footstep that passed every check


@njit
def check_step(terrain: tuple, feas: np.ndarray, rules: np.ndarray, support: np.ndarray,
               swing: np.ndarray, sup_left: bool, x: float, y: float, yaw: float
               ) -> tuple[int, float, float]:
    """The capability, then R1-R3, then the capability with the height, then the body.

    The cheap capability test (no height yet) comes first; the terrain's checks
    (``check_packed``) give the height and the swing apex; the capability is
    checked again with that height (step-up limits); last the body beside the new
    stance (``body_clear``).

    Args:
        terrain: The packed terrain arrays (``check_packed``).
        feas: The packed feasibility parameters (``feasibility_kernels.F_*``).
        rules: The capability's packed step rules (``runtime.capability``).
        support: (x, y, z, yaw) of the support foot.
        swing: (x, y, z, yaw) of the swing foot before the step.
        sup_left: Whether the support foot is the left one.
        x: Touch-down x [m].
        y: Touch-down y [m].
        yaw: Touch-down yaw [rad].

    Returns:
        (slot, z, apex): ``slot`` is the rejection counter's index of the first
        check that failed, or :data:`FEASIBLE`; z [m] and apex [m] as
        ``check_packed`` found them.
    """
    if step_violation(support, swing, sup_left, x, y, math.nan, yaw, rules) != OK:
        return CODE_CAPABILITY - 1, 0.0, 0.0
    code, z, apex = check_packed(terrain, feas, support[2], swing, x, y, yaw)
    if code != CODE_OK:
        return code - 1, z, apex
    if step_violation(support, swing, sup_left, x, y, z, yaw, rules) != OK:
        return CODE_CAPABILITY - 1, z, apex
    if not body_clear(terrain, feas, support, x, y, z, yaw):
        return CODE_BODY - 1, z, apex
    return FEASIBLE, z, apex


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
