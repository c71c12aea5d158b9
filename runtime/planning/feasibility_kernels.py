"""R1-R3 of the thesis (Ch. 3.3), compiled: whether the swing foot can move to a footstep.

:func:`check_transition` is the edge check of both searches (the RRT's tree
growth and A*): R2 (the sole on known, flat-enough cells), R1 (the height step)
and R3 (the lowest swing apex that clears the terrain). The searches pass the
map and the swing basis as ``terrain`` = (elevation [ny, nx], blocks [3, nby,
nbx], blend [2, n], c_start, c_end, c_top, the body check's blocks [3, ., .])
and the R1-R3 scalars as ``feas``,
float64 [FEAS_SIZE] (layout ``F_*``), to :func:`check_packed`
(``feasibility.StepChecker`` builds both).
"""

from __future__ import annotations

import math

import numpy as np

from runtime.angles import wrap_angle
from runtime.jit import njit
from runtime.planning.terrain_kernels import box_max, footprint_range, region_summary

CODE_OK = 0
CODE_UNKNOWN = 1  # R2: a cell under the sole is unknown (NaN) or off the map
CODE_UNEVEN = 2  # R2: cells under the sole differ by more than the tolerance
CODE_HEIGHT_STEP = 3  # R1: |dz| > dz_max
CODE_SWING = 4  # R3: no apex in [h_min, h_max] clears the terrain
FOOTHOLD_CLEARANCE = 0.01  # [m] R3's largest margin where the swing foot only rises or sinks
CODE_CAPABILITY = 5  # beyond what the gait can walk (runtime.capability)
CODE_BODY = 6  # the body (arms, torso) beside the stance would touch terrain (body_clear)
CODE_NAMES = ("ok", "R2 unknown", "R2 uneven", "R1", "R3", "capability", "body")
REJECTION_SLOTS = len(CODE_NAMES)  # counts per code 1.., then one for the search bound

# feas vector layout
F_OX, F_OY, F_RES, F_HALF_LENGTH, F_HALF_WIDTH, F_FLATNESS, F_DZ_MAX, F_CLEARANCE = range(8)
F_SWING_TOLERANCE, F_UNKNOWN_BLOCKS, F_H_MIN, F_H_MAX, F_DH, F_BLOCK_CELLS = range(8, 14)
F_LEVEL_TOLERANCE = 14
F_BODY_HALF_WIDTH, F_BODY_BACK, F_BODY_FRONT, F_BODY_HEIGHT = range(15, 19)
FEAS_SIZE = 19

_EPS = 1e-9  # [m] slack for float round-off in bound comparisons


@njit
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


@njit
def check_packed(terrain: tuple, feas: np.ndarray, support_z: float, swing_start: np.ndarray,
                 x: float, y: float, yaw: float) -> tuple[int, float, float]:
    """:func:`check_transition` with the map and R1-R3 scalars packed."""
    return check_transition(terrain[0], feas[F_OX], feas[F_OY], feas[F_RES], support_z,
                            swing_start, x, y, yaw, feas[F_HALF_LENGTH], feas[F_HALF_WIDTH],
                            feas[F_FLATNESS], feas[F_DZ_MAX], feas[F_CLEARANCE],
                            feas[F_SWING_TOLERANCE], feas[F_UNKNOWN_BLOCKS] > 0.5,
                            feas[F_H_MIN], feas[F_H_MAX], feas[F_DH], terrain[2],
                            feas[F_LEVEL_TOLERANCE], terrain[3], terrain[4], terrain[5],
                            terrain[1], int(feas[F_BLOCK_CELLS]))


BODY_BLOCK_CELLS = 4  # [cells] edge of the blocks body_clear answers whole (terrain[6])


@njit
def body_clear(terrain: tuple, feas: np.ndarray, support: np.ndarray, x: float, y: float,
               z: float, yaw: float) -> bool:
    """Whether the body above the stance (support foot, new foot at (x, y, z, yaw)) is clear.

    The body beside and above the legs (NAO's arms and torso) spans a box around
    the stance midpoint, along the stance heading from ``F_BODY_BACK`` behind to
    ``F_BODY_FRONT`` ahead, ``F_BODY_HALF_WIDTH`` to each side, from
    ``F_BODY_HEIGHT`` over the higher foot up: terrain higher than that inside it
    would touch the robot (a box beside the path, wider than the sole margin R2
    and R3 keep). Unknown cells do not count (R2 and R3 keep the feet off them).
    A half width of 0 switches the check off.

    Exactly the cells whose centres lie in the box (grown by half a cell, as
    ``terrain_kernels.box_cells``) count; the blocks of ``terrain[6]``
    (``BODY_BLOCK_CELLS``) answer for all their cells at once where they lie
    wholly inside or outside the box, or hold nothing that tall.
    """
    half_width = feas[F_BODY_HALF_WIDTH]
    if half_width <= 0.0:
        return True
    elevation, blocks, body_blocks = terrain[0], terrain[1], terrain[6]
    ox, oy, res = feas[F_OX], feas[F_OY], feas[F_RES]
    syaw = support[3]
    heading = math.atan2(math.sin(yaw) + math.sin(syaw), math.cos(yaw) + math.cos(syaw))
    back, front = feas[F_BODY_BACK], feas[F_BODY_FRONT]
    half_length = 0.5 * (back + front)
    ahead = 0.5 * (front - back)  # [m] the box's centre ahead of the midpoint
    c = math.cos(heading)
    s = math.sin(heading)
    cx = 0.5 * (support[0] + x) + ahead * c
    cy = 0.5 * (support[1] + y) + ahead * s
    limit = max(support[2], z) + feas[F_BODY_HEIGHT]
    reach_u = half_length + 0.5 * res
    reach_v = half_width + 0.5 * res
    # the box's world bounds (cell centres within reach, and the cells around them)
    ext_x = abs(c) * reach_u + abs(s) * reach_v + 0.5 * res
    ext_y = abs(s) * reach_u + abs(c) * reach_v + 0.5 * res
    ny, nx = elevation.shape
    _, bhi, _ = region_summary(blocks, int(feas[F_BLOCK_CELLS]), ox, oy, res, ny, nx,
                               cx - ext_x, cx + ext_x, cy - ext_y, cy + ext_y)
    if not math.isnan(bhi) and bhi <= limit:
        return True  # every known cell around is below the body
    b = BODY_BLOCK_CELLS
    spread = 0.5 * (b - 1) * res * (abs(c) + abs(s))  # [m] a block's cell centres, box frame
    nby, nbx = body_blocks.shape[1], body_blocks.shape[2]
    j0 = max(0, int(math.floor((cy - ext_y - oy) / (b * res))))
    j1 = min(nby - 1, int(math.floor((cy + ext_y - oy) / (b * res))))
    i0 = max(0, int(math.floor((cx - ext_x - ox) / (b * res))))
    i1 = min(nbx - 1, int(math.floor((cx + ext_x - ox) / (b * res))))
    for bj in range(j0, j1 + 1):
        for bi in range(i0, i1 + 1):
            if not body_blocks[1, bj, bi] > limit:
                continue  # nothing that tall in it (or nothing known)
            dx = ox + (bi + 0.5) * b * res - cx
            dy = oy + (bj + 0.5) * b * res - cy
            u = abs(c * dx + s * dy)
            v = abs(-s * dx + c * dy)
            if u - spread > reach_u or v - spread > reach_v:
                continue  # wholly outside
            if u + spread <= reach_u and v + spread <= reach_v:
                return False  # wholly inside, and something in it that tall
            for iy in range(bj * b, min(ny, bj * b + b)):
                for ix in range(bi * b, min(nx, bi * b + b)):
                    h = elevation[iy, ix]
                    if not h > limit:
                        continue
                    ex = ox + (ix + 0.5) * res - cx
                    ey = oy + (iy + 0.5) * res - cy
                    if abs(c * ex + s * ey) <= reach_u and abs(-s * ex + c * ey) <= reach_v:
                        return False
    return True
