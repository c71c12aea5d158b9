"""Numba kernels for the planner's inner loop: footprint, swing envelope, nearest vertex.

Each kernel is plain Python with loops (readable, and runnable without the JIT
as ``kernel.py_func``); numba compiles it once and caches the machine code on
disk. A cell belongs to a box when the box (grown by half a cell) contains the
cell centre, i.e. the cells a box overlaps; cells off the map are unknown.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

CODE_OK = 0
CODE_UNKNOWN = 1  # R2: a cell under the sole is unknown (NaN) or off the map
CODE_UNEVEN = 2  # R2: cells under the sole differ by more than the tolerance
CODE_HEIGHT_STEP = 3  # R1: |dz| > dz_max
CODE_SWING = 4  # R3: no apex in [h_min, h_max] clears the terrain
FOOTHOLD_CLEARANCE = 0.01  # [m] R3's largest margin where the swing foot only rises or sinks
CODE_CAPABILITY = 5  # beyond what the gait can walk (runtime.capability)
CODE_NAMES = ("ok", "R2 unknown", "R2 uneven", "R1", "R3", "capability")
REJECTION_SLOTS = len(CODE_NAMES)  # counts per code 1.., then one for the search bound

_EPS = 1e-9  # [m] slack for float round-off in bound comparisons


@njit(cache=True, nogil=True)
def wrap_angle(angle: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return angle - 2.0 * math.pi * math.floor((angle + math.pi) / (2.0 * math.pi))


@njit(cache=True, nogil=True)
def box_window(ox: float, oy: float, res: float, x: float, y: float, yaw: float,
               half_length: float, half_width: float
               ) -> tuple[float, float, float, float, int, int, int, int]:
    """The cells a box at (x, y, yaw) may touch: (cos, sin, reach_u, reach_v, ix0, ix1, iy0, iy1).

    A cell belongs to the box when its centre, in the box frame, is within
    ``reach_u`` x ``reach_v`` (the half sizes grown by half a cell, so every cell
    the box overlaps counts); the index window bounds the search.
    """
    c = math.cos(yaw)
    s = math.sin(yaw)
    reach_u = half_length + 0.5 * res
    reach_v = half_width + 0.5 * res
    ext_x = abs(c) * reach_u + abs(s) * reach_v
    ext_y = abs(s) * reach_u + abs(c) * reach_v
    ix0 = int(math.floor((x - ext_x - ox) / res))
    ix1 = int(math.floor((x + ext_x - ox) / res))
    iy0 = int(math.floor((y - ext_y - oy) / res))
    iy1 = int(math.floor((y + ext_y - oy) / res))
    return c, s, reach_u, reach_v, ix0, ix1, iy0, iy1


@njit(cache=True, nogil=True)
def footprint_range(elevation: np.ndarray, ox: float, oy: float, res: float, x: float,
                    y: float, yaw: float, half_length: float,
                    half_width: float) -> tuple[float, float]:
    """(min, max) height [m] of the cells under a box centred at (x, y) with ``yaw``.

    Returns (nan, nan) when a cell under the box is unknown or off the map.
    """
    c, s, reach_u, reach_v, ix0, ix1, iy0, iy1 = box_window(ox, oy, res, x, y, yaw,
                                                            half_length, half_width)
    ny, nx = elevation.shape
    lo = math.inf
    hi = -math.inf
    for iy in range(iy0, iy1 + 1):
        dy = oy + (iy + 0.5) * res - y
        for ix in range(ix0, ix1 + 1):
            dx = ox + (ix + 0.5) * res - x
            u = c * dx + s * dy
            v = -s * dx + c * dy
            if abs(u) < reach_u and abs(v) < reach_v:
                if iy < 0 or ix < 0 or iy >= ny or ix >= nx:
                    return math.nan, math.nan
                h = elevation[iy, ix]
                if math.isnan(h):
                    return math.nan, math.nan
                lo = min(lo, h)
                hi = max(hi, h)
    return lo, hi


@njit(cache=True, nogil=True)
def box_max(elevation: np.ndarray, ox: float, oy: float, res: float, x: float, y: float,
            yaw: float, half_length: float, half_width: float, unknown_blocks: bool) -> float:
    """Highest terrain [m] under a box; +inf if it covers unknown cells and they block."""
    c, s, reach_u, reach_v, ix0, ix1, iy0, iy1 = box_window(ox, oy, res, x, y, yaw,
                                                            half_length, half_width)
    ny, nx = elevation.shape
    hi = -math.inf
    for iy in range(iy0, iy1 + 1):
        dy = oy + (iy + 0.5) * res - y
        for ix in range(ix0, ix1 + 1):
            dx = ox + (ix + 0.5) * res - x
            u = c * dx + s * dy
            v = -s * dx + c * dy
            if abs(u) < reach_u and abs(v) < reach_v:
                if iy < 0 or ix < 0 or iy >= ny or ix >= nx:
                    if unknown_blocks:
                        return math.inf
                    continue
                h = elevation[iy, ix]
                if math.isnan(h):
                    if unknown_blocks:
                        return math.inf
                    continue
                hi = max(hi, h)
    return hi


def block_summary(elevation: np.ndarray, block_cells: int) -> np.ndarray:
    """Terrain envelope: per block of ``block_cells`` x ``block_cells`` cells, (min, max, unknown).

    Returns [3, nby, nbx]: lowest and highest known height [m] and 1.0 where the
    block holds an unknown cell (padding beyond the map counts as unknown).
    """
    ny, nx = elevation.shape
    b = block_cells
    nby, nbx = -(-ny // b), -(-nx // b)
    padded = np.full((nby * b, nbx * b), np.nan)
    padded[:ny, :nx] = elevation
    tiles = padded.reshape(nby, b, nbx, b)
    unknown = np.isnan(tiles)
    out = np.empty((3, nby, nbx))
    out[0] = np.where(unknown, np.inf, tiles).min(axis=(1, 3))
    out[1] = np.where(unknown, -np.inf, tiles).max(axis=(1, 3))
    out[2] = unknown.any(axis=(1, 3))
    return out


@njit(cache=True, nogil=True)
def region_summary(blocks: np.ndarray, block_cells: int, ox: float, oy: float, res: float,
                   ny: int, nx: int, x_lo: float, x_hi: float, y_lo: float,
                   y_hi: float) -> tuple[float, float, bool]:
    """(min, max, any unknown) over the blocks covering a world rectangle (a superset).

    A rectangle reaching beyond the map reports unknown.
    """
    ix0 = int(math.floor((x_lo - ox) / res))
    ix1 = int(math.floor((x_hi - ox) / res))
    iy0 = int(math.floor((y_lo - oy) / res))
    iy1 = int(math.floor((y_hi - oy) / res))
    if ix0 < 0 or iy0 < 0 or ix1 >= nx or iy1 >= ny:
        return math.nan, math.nan, True
    lo = math.inf
    hi = -math.inf
    unknown = False
    for by in range(iy0 // block_cells, iy1 // block_cells + 1):
        for bx in range(ix0 // block_cells, ix1 // block_cells + 1):
            lo = min(lo, blocks[0, by, bx])
            hi = max(hi, blocks[1, by, bx])
            if blocks[2, by, bx] > 0.0:
                unknown = True
    return lo, hi, unknown


@njit(cache=True, nogil=True)
def check_transition(elevation: np.ndarray, ox: float, oy: float, res: float,
                     support_z: float, swing_start: np.ndarray, x: float, y: float, yaw: float,
                     half_length: float, half_width: float, flatness_tolerance: float,
                     dz_max: float, clearance: float, swing_tolerance: float,
                     unknown_blocks: bool, h_min: float, h_max: float, dh: float,
                     blend: np.ndarray, level_tolerance: float, c_start: np.ndarray,
                     c_end: np.ndarray, c_top: np.ndarray, blocks: np.ndarray,
                     block_cells: int) -> tuple[int, float, float]:
    """R2, R1, R3 for moving the swing foot from ``swing_start`` to (x, y, ., yaw).

    The swing samples are ``runtime.swing.swing_path`` written in its basis:
    horizontal = start + (end - start) * blend, z = c_start * z0 + c_end * z1
    + c_top * (max(z0, z1) + h) (see ``SwingBasis``); ``blend`` is [2, n]: row 0
    for a swing that stays level (footholds within ``level_tolerance``), row 1
    for one that changes height.

    Returns:
        (code, z [m], apex [m]): code CODE_OK when feasible; z is the footstep
        height (midrange of the cells under the sole); apex the lowest clear h.

    ``blocks`` (:func:`block_summary`) answer the common cases without visiting
    cells: a sole over uniform blocks, a swing over blocks no higher than its
    lowest interior sample. Both shortcuts give exactly the full check's answer.
    """
    ny, nx = elevation.shape
    reach = math.sqrt(half_length * half_length + half_width * half_width) + res
    blo, bhi, bunknown = region_summary(blocks, block_cells, ox, oy, res, ny, nx, x - reach,
                                        x + reach, y - reach, y + reach)
    if not bunknown and blo == bhi:
        lo = blo
        hi = bhi
    else:
        lo, hi = footprint_range(elevation, ox, oy, res, x, y, yaw, half_length, half_width)
    if math.isnan(lo):
        return CODE_UNKNOWN, math.nan, math.nan
    if hi - lo > 2.0 * flatness_tolerance + _EPS:
        return CODE_UNEVEN, math.nan, math.nan
    z = 0.5 * (lo + hi)
    if abs(z - support_z) > dz_max + _EPS:
        return CODE_HEIGHT_STEP, z, math.nan
    n = blend.shape[1]
    x0 = swing_start[0]
    y0 = swing_start[1]
    z0 = swing_start[2]
    yaw0 = swing_start[3]
    row = 0 if abs(z - z0) < level_tolerance else 1
    dyaw = wrap_angle(yaw - yaw0)
    hl = half_length + clearance
    hw = half_width + clearance
    # along the sole and over its footholds the foot keeps at most the foothold's margin
    # (a riser 1 cm from the toe or heel is walkable); sideways the margin grows to the
    # full clearance mid-travel, where a real foot sways farthest from its path
    rise_clearance = min(clearance, FOOTHOLD_CLEARANCE)
    top = max(z0, z)
    # shortcut: the terrain around the whole sweep is below every interior sample at h_min
    sweep = math.sqrt(hl * hl + hw * hw) + res
    blo, bhi, bunknown = region_summary(blocks, block_cells, ox, oy, res, ny, nx,
                                        min(x0, x) - sweep, max(x0, x) + sweep,
                                        min(y0, y) - sweep, max(y0, y) + sweep)
    if not (bunknown and unknown_blocks) and not math.isnan(bhi):
        lowest = math.inf
        for k in range(1, n - 1):
            lowest = min(lowest, c_start[k] * z0 + c_end[k] * z + c_top[k] * (top + h_min))
        if bhi <= lowest + swing_tolerance:
            return CODE_OK, z, h_min
    # lowest apex that clears every interior sample: z_k(h) = base_k + c_top[k] h grows
    # with h, so sample k needs h >= (terrain_k - tolerance - base_k) / c_top[k]
    needed = -math.inf
    last_blend = -1.0
    upper = math.inf  # block bound on the terrain under the current sample's box
    terrain = math.nan  # exact terrain maximum there (box_max), computed when needed
    for k in range(1, n - 1):  # lift-off and touch-down are footholds, not collisions
        b = blend[row, k]
        if b != last_blend:  # the path holds still while the foot rises: same box
            last_blend = b
            bx = x0 + (x - x0) * b
            by = y0 + (y - y0) * b
            byaw = yaw0 + dyaw * b
            hl = half_length + rise_clearance
            hw = half_width + rise_clearance + (clearance - rise_clearance) * (
                1.0 - abs(2.0 * b - 1.0))
            cb = abs(math.cos(byaw))
            sb = abs(math.sin(byaw))
            ext_x = cb * (hl + res) + sb * (hw + res)
            ext_y = sb * (hl + res) + cb * (hw + res)
            blo, bhi, bunknown = region_summary(blocks, block_cells, ox, oy, res, ny, nx,
                                                bx - ext_x, bx + ext_x, by - ext_y, by + ext_y)
            upper = math.inf if (bunknown and unknown_blocks) else bhi
            terrain = math.nan
        base = c_start[k] * z0 + c_end[k] * z + c_top[k] * top
        if upper - swing_tolerance - base <= 0.0:
            continue  # the blocks around the box are all below this sample: clear
        if math.isnan(terrain):
            terrain = box_max(elevation, ox, oy, res, bx, by, byaw, hl, hw, unknown_blocks)
        excess = terrain - swing_tolerance - base
        if excess > 0.0:
            if c_top[k] <= 0.0:
                return CODE_SWING, z, math.nan
            needed = max(needed, excess / c_top[k])
            if needed > h_max + _EPS:
                return CODE_SWING, z, math.nan
    # thesis lines 9-13: h from h_min in steps of dh until collision free
    i = 0
    h = h_min
    while h <= h_max + _EPS:
        if h >= needed:
            return CODE_OK, z, h
        i += 1
        h = h_min + i * dh
    return CODE_SWING, z, math.nan


@njit(cache=True, nogil=True)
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


@njit(cache=True, nogil=True)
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


@njit(cache=True, nogil=True)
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


LATTICE_UNREACHABLE = -1.0  # lattice_cost: no foothold chain reaches the goal from here


@njit(cache=True, nogil=True)
def lattice_cost(level: np.ndarray, lattice: np.ndarray, x: float, y: float, yaw: float,
                 support_left: bool) -> float:
    """Lower bound on the cost to go from ``lattice_cost_to_go`` for a foot placed last there.

    ``lattice`` = (ox, oy, cell, yaw0, bin width, enabled, cost per unit, offset):
    the bound is units * cost per unit - offset (see ``astar.LatticeBound``).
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


@njit(cache=True, nogil=True)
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


@njit(cache=True, nogil=True)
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


@njit(cache=True, nogil=True)
def lattice_cost_to_go(valid: np.ndarray, lo: np.ndarray, hi: np.ndarray, ox: float, oy: float,
                       cell: float, prims: np.ndarray, shifts: np.ndarray, yaw_bins: int,
                       yaw0: float, goal: np.ndarray, dz_max: float,
                       edge_cost: np.ndarray) -> np.ndarray:
    """Least cost to the goal from each foothold cell, ignoring R3 and the other foot.

    A foothold state is (side, yaw bin, cell) of the foot placed last. Each step
    puts the other foot at ``support + R(yaw) u`` for a primitive u of the
    support's side, at ``edge_cost`` (integer units; the same for every
    primitive gives the step count). Every real pose lies in its cell, and its
    successor lies within half a cell of the successor of the cell centre, so
    linking a cell to every cell that square overlaps (``shifts``)
    over-approximates the real steps: the costs are lower bounds. Dial's
    algorithm (a bucket queue over the integer costs), backwards from the goal.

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

    Returns:
        int32 [2, yaw_bins, ny, nx]: cost units (>= 1) to put the midpoint in the
        goal, -1 where no chain of footholds gets there.
    """
    ny, nx = valid.shape[1], valid.shape[2]
    n = prims.shape[1]
    dist = np.full((2, yaw_bins, ny, nx), -1, dtype=np.int32)
    slack = 0.5 * cell * math.sqrt(2.0)
    bin_width = 2.0 * math.pi / yaw_bins
    reach = 0.0
    span = 1
    for j in range(n):
        reach = max(reach, math.sqrt(prims[0, j, 0] ** 2 + prims[0, j, 1] ** 2))
        span = max(span, edge_cost[0, j] + 1, edge_cost[1, j] + 1)
    # bucket queue: entries (state, cost) linked per cost modulo span; stale ones skipped
    capacity = 2 * yaw_bins * ny * nx + 16  # grown when a state improves more than once
    entry_state = np.empty(capacity, dtype=np.int64)
    entry_cost = np.empty(capacity, dtype=np.int32)
    entry_next = np.empty(capacity, dtype=np.int64)
    head = np.full(span, -1, dtype=np.int64)
    used = 0
    live = 0
    plane = ny * nx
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
                        dist[side, yb, iy, ix] = best
                        state = (side * yaw_bins + yb) * plane + iy * nx + ix
                        entry_state[used] = state
                        entry_cost[used] = best
                        entry_next[used] = head[best % span]
                        head[best % span] = used
                        used += 1
                        live += 1
    # Dial: costs in increasing order; A precedes B when A's successor square overlaps B
    current = 0
    while live > 0:
        bucket = current % span
        e = head[bucket]
        head[bucket] = -1
        while e >= 0:
            nxt = entry_next[e]
            live -= 1
            k = entry_cost[e]
            if k != current:  # belongs to a later round of this bucket
                entry_next[e] = head[bucket]
                head[bucket] = e
                live += 1
                e = nxt
                continue
            state = entry_state[e]
            e = nxt
            ix_b = state % nx
            iy_b = (state // nx) % ny
            yb_b = (state // plane) % yaw_bins
            side_b = state // (plane * yaw_bins)
            if dist[side_b, yb_b, iy_b, ix_b] != k:
                continue  # stale: reached more cheaply since
            side_a = 1 - side_b
            lo_b = lo[yb_b, iy_b, ix_b]
            hi_b = hi[yb_b, iy_b, ix_b]
            for j in range(n):
                yb_a = (yb_b - int(prims[side_a, j, 2])) % yaw_bins
                cost = k + edge_cost[side_a, j]
                for q in range(4):
                    ix = ix_b - shifts[side_a, yb_a, j, q, 0]
                    iy = iy_b - shifts[side_a, yb_a, j, q, 1]
                    if ix < 0 or iy < 0 or ix >= nx or iy >= ny:
                        continue
                    if not valid[yb_a, iy, ix]:
                        continue
                    old = dist[side_a, yb_a, iy, ix]
                    if 0 <= old <= cost:
                        continue
                    if (lo_b - hi[yb_a, iy, ix] > dz_max + _EPS
                            or lo[yb_a, iy, ix] - hi_b > dz_max + _EPS):
                        continue
                    dist[side_a, yb_a, iy, ix] = cost
                    if used == entry_state.shape[0]:  # grow the entry pool
                        bigger = 2 * used
                        es = np.empty(bigger, dtype=np.int64)
                        ec = np.empty(bigger, dtype=np.int32)
                        en = np.empty(bigger, dtype=np.int64)
                        es[:used] = entry_state[:used]
                        ec[:used] = entry_cost[:used]
                        en[:used] = entry_next[:used]
                        entry_state, entry_cost, entry_next = es, ec, en
                    entry_state[used] = (side_a * yaw_bins + yb_a) * plane + iy * nx + ix
                    entry_cost[used] = cost
                    entry_next[used] = head[cost % span]
                    head[cost % span] = used
                    used += 1
                    live += 1
        current += 1
    return dist
