"""A*'s foothold lattice, compiled: which map blocks hold footholds and the steps between them.

The lattice bounds A*'s remaining steps from below (``cost_to_go.CostToGo``):
:func:`oriented_footholds` finds the cells that can hold a foothold centre per
heading, :func:`foothold_hops` counts the hops over blocks, and
:func:`lattice_cost_to_go` the cost to the goal over the lattice, read by
:func:`lattice_cost`.
"""

from __future__ import annotations

import math

import numpy as np

from runtime.jit import njit
from runtime.planning.dial_kernels import UNSEEN, costs_to_go, layer_states
from runtime.planning.terrain_kernels import footprint_range, region_summary

LATTICE_UNREACHABLE = -1.0  # lattice_cost: no foothold chain reaches the goal from here

_EPS = 1e-9  # [m] slack for float round-off in bound comparisons
_NO_FOOTHOLD = UNSEEN - 1  # lattice_cost_to_go: no foothold in that cell at that yaw


@njit
def lattice_cost(level: np.ndarray, lattice: np.ndarray, x: float, y: float, yaw: float,
                 support_left: bool) -> float:
    """Lower bound on the cost to go from ``lattice_cost_to_go`` for a foot placed last there.

    ``lattice`` = (ox, oy, cell, yaw0, bin width, enabled, cost per unit, offset):
    the bound is units * cost per unit - offset (see ``lattice_bound.LatticeBound``).
    Returns 0 where it knows nothing (disabled, off the grid or off the yaw
    lattice) and :data:`LATTICE_UNREACHABLE` where no foothold chain reaches the goal.
    """
    if lattice[5] <= 0.0:
        return 0.0
    k = (yaw - lattice[3]) / lattice[4]
    kr = math.floor(k + 0.5)
    if abs(k - kr) > 1e-6:
        return 0.0
    bins = level.shape[1]
    yb = int(kr) % bins
    ix = int(math.floor((x - lattice[0]) / lattice[2]))
    iy = int(math.floor((y - lattice[1]) / lattice[2]))
    if ix < 0 or iy < 0 or iy >= level.shape[2] or ix >= level.shape[3]:
        return 0.0
    value = level[1 if support_left else 0, yb, iy, ix]
    if value < 0:
        return LATTICE_UNREACHABLE
    return max(0.0, value * lattice[6] - lattice[7])


@njit
def foothold_hops(node_lo: np.ndarray, node_hi: np.ndarray, node_x: np.ndarray,
                  node_y: np.ndarray, goal_nodes: np.ndarray, hop: float,
                  dz_max: float) -> np.ndarray:
    """Fewest hops from each node to a goal node (BFS; -1 when unreachable).

    Nodes are map blocks that may hold a foothold centre, with the height interval
    [lo, hi] of those centres; two nodes are linked when their centres are within
    ``hop`` and their intervals allow |dz| <= dz_max. Every step of a plan adds one
    foothold within one catalogue reach and dz_max of the previous one, so these
    hops bound the steps from below.
    """
    n = node_x.shape[0]
    hops = np.full(n, -1, dtype=np.int64)
    queue = np.empty(n, dtype=np.int64)
    head = 0
    tail = 0
    for g in goal_nodes:
        hops[g] = 0
        queue[tail] = g
        tail += 1
    hop2 = hop * hop
    while head < tail:
        a = queue[head]
        head += 1
        for b in range(n):
            if hops[b] >= 0:
                continue
            dx = node_x[a] - node_x[b]
            dy = node_y[a] - node_y[b]
            if dx * dx + dy * dy > hop2:
                continue
            if node_lo[b] - node_hi[a] > dz_max + _EPS or node_lo[a] - node_hi[b] > dz_max + _EPS:
                continue
            hops[b] = hops[a] + 1
            queue[tail] = b
            tail += 1
    return hops


@njit
def oriented_footholds(elevation: np.ndarray, ox: float, oy: float, res: float, block: int,
                       by0: int, bx0: int, ny: int, nx: int, half_length: float,
                       half_width: float, yaw0: float, yaw_bins: int, tolerance: float,
                       blocks: np.ndarray, block_cells: int
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per yaw bin and block of ``block`` cells: can a foot centred in it stand there?

    A sole centred anywhere in the block, at the bin's yaw, covers every cell
    whose centre lies in the sole box shrunk by the block's half diagonal (and
    half a cell when the block centre is a cell corner) around the block centre.
    If those are unknown or spread beyond the R2 band, no foothold lies there.

    Blocks ``by0 .. by0 + ny``, ``bx0 .. bx0 + nx`` of the map are evaluated.
    Where the terrain envelope (``blocks``, :func:`block_summary`) is one known
    height all around, every yaw is valid without visiting cells (the same answer).

    Returns:
        valid [bins, ny, nx] and the footstep height interval [z_lo, z_hi] [m].
    """
    size = block * res
    shrink = size * math.sqrt(0.5) + (res * math.sqrt(0.5) if block % 2 == 0 else 0.0)
    hl = half_length - shrink - 0.5 * res
    hw = half_width - shrink - 0.5 * res
    valid = np.zeros((yaw_bins, ny, nx), dtype=np.bool_)
    z_lo = np.full((yaw_bins, ny, nx), np.inf)
    z_hi = np.full((yaw_bins, ny, nx), -np.inf)
    if hl <= 0.0 or hw <= 0.0:
        return valid, z_lo, z_hi
    map_ny, map_nx = elevation.shape
    reach = math.sqrt((hl + res) ** 2 + (hw + res) ** 2) + res  # any yaw
    uniform = np.zeros((ny, nx), dtype=np.bool_)
    for iy in range(ny):
        cy = oy + (by0 + iy + 0.5) * size
        for ix in range(nx):
            cx = ox + (bx0 + ix + 0.5) * size
            blo, bhi, bunknown = region_summary(blocks, block_cells, ox, oy, res, map_ny,
                                                map_nx, cx - reach, cx + reach, cy - reach,
                                                cy + reach)
            if not bunknown and blo == bhi:
                uniform[iy, ix] = True
                for b in range(yaw_bins):
                    valid[b, iy, ix] = True
                    z_lo[b, iy, ix] = bhi - tolerance
                    z_hi[b, iy, ix] = blo + tolerance
    for b in range(yaw_bins):
        yaw = yaw0 + b * 2.0 * math.pi / yaw_bins
        for iy in range(ny):
            cy = oy + (by0 + iy + 0.5) * size
            for ix in range(nx):
                if uniform[iy, ix]:
                    continue
                cx = ox + (bx0 + ix + 0.5) * size
                lo, hi = footprint_range(elevation, ox, oy, res, cx, cy, yaw, hl, hw)
                if math.isnan(lo) or hi - lo > 2.0 * tolerance + _EPS:
                    continue
                valid[b, iy, ix] = True
                z_lo[b, iy, ix] = hi - tolerance  # the footstep is within the band of
                z_hi[b, iy, ix] = lo + tolerance  # every covered cell
    return valid, z_lo, z_hi


@njit
def lattice_cost_to_go(valid: np.ndarray, lo: np.ndarray, hi: np.ndarray, ox: float, oy: float,
                       cell: float, prims: np.ndarray, shifts: np.ndarray, yaw_bins: int,
                       yaw0: float, goal: np.ndarray, dz_max: float,
                       edge_cost: np.ndarray, probe: np.ndarray, ratio: float,
                       margin: int) -> np.ndarray:
    """Least cost to the goal from each foothold cell, ignoring R3 and the other foot.

    A foothold state is (side, yaw bin, cell) of the foot placed last. Each step
    puts the other foot at ``support + R(yaw) u`` for a primitive u of the
    support's side, at ``edge_cost`` (integer units; the same for every
    primitive gives the step count). Every real pose lies in its cell, and its
    successor lies within half a cell of the successor of the cell centre, so
    linking a cell to every cell that square overlaps (``shifts``)
    over-approximates the real steps: the costs are lower bounds. Dial's
    algorithm (``dial_kernels.costs_to_go``), backwards from the goal.

    Args:
        valid: [yaw_bins, ny, nx] cells that may hold a foothold centre at that yaw.
        lo: [yaw_bins, ny, nx] lowest footstep height [m] there.
        hi: [yaw_bins, ny, nx] highest footstep height [m] there.
        ox: World x [m] of the grid's outer corner.
        oy: World y [m] of the grid's outer corner.
        cell: Cell edge [m].
        prims: [2, n, 3] primitives (dx, dy, dyaw in bins) for a right (0) and a
            left (1) support.
        shifts: [2, yaw_bins, n, 4, 2] cell offsets (dix, diy) of the cells the
            successor square of primitive n at that yaw may overlap.
        yaw_bins: Yaw lattice size (the catalogue's yaws are multiples of 2 pi / yaw_bins).
        yaw0: Yaw [rad] of bin 0.
        goal: (x, y, radius): the goal circle for the feet midpoint.
        dz_max: R1 limit [m].
        edge_cost: int32 [2, n] cost units of primitive n for a right (0) and a
            left (1) support, each >= 1.
        probe: int64 [p] cells iy * nx + ix (the start's feet), every layer of which
            sets the horizon (``dial_kernels.costs_to_go``); empty: none.
        ratio: Horizon ratio (<= 0: none).
        margin: Horizon margin [units].

    Returns:
        int32 [2, yaw_bins, ny, nx]: cost units (>= 1) to put the midpoint in the
        goal, -1 where no chain of footholds gets there.
    """
    ny, nx = valid.shape[1], valid.shape[2]
    n = prims.shape[1]
    layers = 2 * yaw_bins  # layer side * yaw_bins + yaw bin
    dist = np.full((layers, ny, nx), _NO_FOOTHOLD, dtype=np.int32)
    for layer in range(layers):
        for iy in range(ny):
            for ix in range(nx):
                if valid[layer % yaw_bins, iy, ix]:
                    dist[layer, iy, ix] = UNSEEN
    slack = 0.5 * cell * math.sqrt(2.0)
    bin_width = 2.0 * math.pi / yaw_bins
    reach = 0.0
    for j in range(n):
        reach = max(reach, math.sqrt(prims[0, j, 0] ** 2 + prims[0, j, 1] ** 2))
    seeds = np.empty(layers * ny * nx, dtype=np.int64)
    n_seeds = 0
    # cost of one step that puts the midpoint (support + successor) / 2 in the goal
    near = goal[2] + slack + 0.5 * reach
    for iy in range(ny):
        ay = oy + (iy + 0.5) * cell
        for ix in range(nx):
            ax = ox + (ix + 0.5) * cell
            if math.sqrt((ax - goal[0]) ** 2 + (ay - goal[1]) ** 2) > near:
                continue
            for side in range(2):
                for yb in range(yaw_bins):
                    if not valid[yb, iy, ix]:
                        continue
                    yaw = yaw0 + yb * bin_width
                    c = math.cos(yaw)
                    s = math.sin(yaw)
                    best = -1
                    for j in range(n):
                        if best >= 0 and edge_cost[side, j] >= best:
                            continue
                        mx = ax + 0.5 * (c * prims[side, j, 0] - s * prims[side, j, 1])
                        my = ay + 0.5 * (s * prims[side, j, 0] + c * prims[side, j, 1])
                        if math.sqrt((mx - goal[0]) ** 2 + (my - goal[1]) ** 2) > goal[2] + slack:
                            continue
                        yg = (yb + int(prims[side, j, 2])) % yaw_bins
                        for q in range(4):
                            jx = ix + shifts[side, yb, j, q, 0]
                            jy = iy + shifts[side, yb, j, q, 1]
                            if (0 <= jy < ny and 0 <= jx < nx and valid[yg, jy, jx]
                                    and lo[yg, jy, jx] - hi[yb, iy, ix] <= dz_max + _EPS
                                    and lo[yb, iy, ix] - hi[yg, jy, jx] <= dz_max + _EPS):
                                best = edge_cost[side, j]
                                break
                    if best >= 0:
                        dist[side * yaw_bins + yb, iy, ix] = best
                        seeds[n_seeds] = ((side * yaw_bins + yb) * ny + iy) * nx + ix
                        n_seeds += 1
    # the moves into a foothold B (side b, yaw bin yb): the step from each A of the other
    # side whose successor square (primitive j) overlaps B's cell
    per_layer = 4 * n
    first = np.arange(layers + 1) * per_layer
    move_layer = np.empty(layers * per_layer, dtype=np.int64)
    move_shift = np.empty((layers * per_layer, 2), dtype=np.int64)
    move_cost = np.empty(layers * per_layer, dtype=np.int64)
    move_rise = np.full(layers * per_layer, dz_max)
    for side_b in range(2):
        side_a = 1 - side_b
        for yb_b in range(yaw_bins):
            i = (side_b * yaw_bins + yb_b) * per_layer
            for j in range(n):
                yb_a = (yb_b - int(prims[side_a, j, 2])) % yaw_bins
                for q in range(4):
                    move_layer[i] = side_a * yaw_bins + yb_a
                    move_shift[i, 0] = shifts[side_a, yb_a, j, q, 0]
                    move_shift[i, 1] = shifts[side_a, yb_a, j, q, 1]
                    move_cost[i] = edge_cost[side_a, j]
                    i += 1
    costs_to_go(dist, seeds[:n_seeds], lo, hi, np.arange(layers) % yaw_bins, first, move_layer,
                move_shift, move_cost, move_rise, layer_states(probe, layers, ny * nx), ratio,
                margin)
    out = dist.reshape((2, yaw_bins, ny, nx))
    for side in range(2):  # no foothold: no chain either
        for yb in range(yaw_bins):
            for iy in range(ny):
                for ix in range(nx):
                    if out[side, yb, iy, ix] < UNSEEN:
                        out[side, yb, iy, ix] = UNSEEN
    return out
