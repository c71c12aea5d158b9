"""The per-foot bound of A*'s heuristic, compiled: each foot's own swings to the goal.

:func:`foot_cost_to_go` builds the table (Dial's search, ``dial_kernels``) over
(yaw bin, 2 cm cell) of one foot; :func:`foot_cost` reads it for a foot pose
inside the search (``astar_kernels.cost_to_go`` sums both feet's). The swings
and their cell moves come from ``lattice_bound.LatticeBound``.
"""

from __future__ import annotations

import math

import numpy as np

from runtime.jit import njit
from runtime.planning.dial_kernels import UNSEEN, costs_to_go, layer_states

FOOT_NO_FOOTHOLD = -2  # foot_cost_to_go: no foothold in that cell at that yaw (no bound)


@njit
def foot_cost_to_go(valid: np.ndarray, lo: np.ndarray, hi: np.ndarray, ox: float, oy: float,
                    cell: float, turns: np.ndarray, moves: np.ndarray, move_overlap: np.ndarray,
                    move_cost: np.ndarray, move_count: np.ndarray, goal: np.ndarray,
                    dz_max: float, band: float, probe: np.ndarray, ratio: float,
                    margin: int) -> np.ndarray:
    """Least cost of one foot's own swings to the goal, from each (yaw bin, cell) it may stand on.

    A swing is two catalogue steps (the other foot's, then this foot's) seen from
    this foot. When the sole at lift-off and the one at touch-down share a map
    cell (``move_overlap``), R2 holds both footsteps within the flatness band of
    that cell, so their heights differ by at most ``band`` (twice the
    tolerance): a foot changes level only by a swing longer than its sole
    (never by a backward or short step). Otherwise each of the two steps rises
    at most ``dz_max``. Every real pose lies in its cell and its landing within
    the square of cells its move lists, so the costs bound the real ones from
    below (the other foot, R3 and the capability left out). Dial's algorithm
    (``dial_kernels.costs_to_go``), backwards from the goal.

    Args:
        valid: [bins, ny, nx] cells that may hold a foothold centre at that yaw.
        lo: [bins, ny, nx] lowest footstep height [m] there.
        hi: [bins, ny, nx] highest footstep height [m] there.
        ox: World x [m] of the grid's outer corner.
        oy: World y [m] of the grid's outer corner.
        cell: Cell edge [m].
        turns: int32 [t] the swings' yaw changes [bins].
        moves: int32 [bins, t, m, 2] cell offsets (dix, diy) a swing from a foot at
            that yaw bin, turning by ``turns[t]``, may land on.
        move_overlap: [bins, t, m] that swing's soles share a cell.
        move_cost: int32 [bins, t, m] cost units (>= 1) of the step that ends it.
        move_count: int32 [bins, t] moves in use.
        goal: (x, y, radius): the circle the foot must reach (cost 0 there).
        dz_max: R1 limit [m] of one step.
        band: Largest height difference [m] of two footsteps over one cell.
        probe: int64 [p] cells iy * nx + ix (the start's feet), every yaw bin of which
            sets the horizon (``dial_kernels.costs_to_go``); empty: none.
        ratio: Horizon ratio (<= 0: none).
        margin: Horizon margin [units].

    Returns:
        int32 [bins, ny, nx]: cost units to the goal circle, -1 where none gets there,
        :data:`FOOT_NO_FOOTHOLD` where no foothold is (a start stance may stand there:
        the map under the robot's own feet may be unknown).
    """
    bins, ny, nx = valid.shape
    dist = np.full((bins, ny, nx), FOOT_NO_FOOTHOLD, dtype=np.int32)
    for yb in range(bins):
        for iy in range(ny):
            for ix in range(nx):
                if valid[yb, iy, ix]:
                    dist[yb, iy, ix] = UNSEEN
    seeds = np.empty(bins * ny * nx, dtype=np.int64)
    n_seeds = 0
    near = goal[2] + 0.5 * cell * math.sqrt(2.0)  # a pose in the cell may be in the circle
    for iy in range(ny):
        ay = oy + (iy + 0.5) * cell
        for ix in range(nx):
            ax = ox + (ix + 0.5) * cell
            if math.sqrt((ax - goal[0]) ** 2 + (ay - goal[1]) ** 2) > near:
                continue
            for yb in range(bins):
                if valid[yb, iy, ix]:
                    dist[yb, iy, ix] = 0
                    seeds[n_seeds] = (yb * ny + iy) * nx + ix
                    n_seeds += 1
    # the moves into a foot at yaw bin yb_b: every swing that ends there, from yb_b - turn
    first = np.zeros(bins + 1, dtype=np.int64)
    for yb_b in range(bins):
        first[yb_b + 1] = first[yb_b]
        for t in range(turns.shape[0]):
            first[yb_b + 1] += move_count[(yb_b - turns[t]) % bins, t]
    total = first[bins]
    move_layer = np.empty(total, dtype=np.int64)
    move_shift = np.empty((total, 2), dtype=np.int64)
    move_cost_of = np.empty(total, dtype=np.int64)
    move_rise = np.empty(total)
    for yb_b in range(bins):
        i = first[yb_b]
        for t in range(turns.shape[0]):
            yb_a = (yb_b - turns[t]) % bins
            for m in range(move_count[yb_a, t]):
                move_layer[i] = yb_a
                move_shift[i, 0] = moves[yb_a, t, m, 0]
                move_shift[i, 1] = moves[yb_a, t, m, 1]
                move_cost_of[i] = move_cost[yb_a, t, m]
                move_rise[i] = band if move_overlap[yb_a, t, m] else 2.0 * dz_max
                i += 1
    costs_to_go(dist, seeds[:n_seeds], lo, hi, np.arange(bins), first, move_layer, move_shift,
                move_cost_of, move_rise, layer_states(probe, bins, ny * nx), ratio, margin)
    return dist


@njit
def foot_cost(feet: np.ndarray, lattice: np.ndarray, x: float, y: float, yaw: float,
              left: bool) -> float:
    """Lower bound on the cost of the swings left to the foot at (x, y, yaw) (``feet[left]``).

    ``lattice`` as for ``lattice_kernels.lattice_cost`` (its index 6: cost per
    unit). 0 where the bound knows nothing (off the grid or the yaw lattice, no
    foothold there, or no per-foot costs), -1 where the foot cannot reach the goal.
    """
    if lattice[5] <= 0.0 or feet.shape[1] == 1 or math.isnan(yaw):
        return 0.0
    k = (yaw - lattice[3]) / lattice[4]
    kr = math.floor(k + 0.5)
    if abs(k - kr) > 1e-6:
        return 0.0
    yb = int(kr) % feet.shape[1]
    ix = int(math.floor((x - lattice[0]) / lattice[2]))
    iy = int(math.floor((y - lattice[1]) / lattice[2]))
    if ix < 0 or iy < 0 or iy >= feet.shape[2] or ix >= feet.shape[3]:
        return 0.0
    value = feet[1 if left else 0, yb, iy, ix]
    if value == FOOT_NO_FOOTHOLD:
        return 0.0
    if value < 0:
        return -1.0
    return value * lattice[6]


__all__ = ["FOOT_NO_FOOTHOLD", "foot_cost", "foot_cost_to_go"]
