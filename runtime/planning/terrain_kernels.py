"""Terrain queries of the planner, compiled: the cells under a box, their range and envelope.

Each kernel is plain Python with loops (readable, and runnable without the JIT
as ``kernel.py_func``); numba compiles it once and caches the machine code on
disk. A cell belongs to a box when the box (grown by half a cell) contains the
cell centre, i.e. the cells a box overlaps; cells off the map are unknown.
"""

from __future__ import annotations

import math

import numpy as np

from runtime.jit import njit


@njit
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


@njit
def box_cells(elevation: np.ndarray, ox: float, oy: float, res: float, x: float, y: float,
              yaw: float, half_length: float, half_width: float,
              stop_at_unknown: bool) -> tuple[float, float, bool]:
    """(min, max) height [m] of the known cells under a box, and whether it covers unknown ones.

    Cells off the map count as unknown. ``stop_at_unknown`` returns at the first
    unknown cell (the range is then partial): for callers that need no more.
    """
    c, s, reach_u, reach_v, ix0, ix1, iy0, iy1 = box_window(ox, oy, res, x, y, yaw,
                                                            half_length, half_width)
    ny, nx = elevation.shape
    lo = math.inf
    hi = -math.inf
    unknown = False
    for iy in range(iy0, iy1 + 1):
        dy = oy + (iy + 0.5) * res - y
        for ix in range(ix0, ix1 + 1):
            dx = ox + (ix + 0.5) * res - x
            u = c * dx + s * dy
            v = -s * dx + c * dy
            if abs(u) < reach_u and abs(v) < reach_v:
                if iy < 0 or ix < 0 or iy >= ny or ix >= nx or math.isnan(elevation[iy, ix]):
                    unknown = True
                    if stop_at_unknown:
                        return lo, hi, True
                    continue
                h = elevation[iy, ix]
                lo = min(lo, h)
                hi = max(hi, h)
    return lo, hi, unknown


@njit
def footprint_range(elevation: np.ndarray, ox: float, oy: float, res: float, x: float,
                    y: float, yaw: float, half_length: float,
                    half_width: float) -> tuple[float, float]:
    """(min, max) height [m] of the cells under a box centred at (x, y) with ``yaw``.

    Returns (nan, nan) when a cell under the box is unknown or off the map.
    """
    lo, hi, unknown = box_cells(elevation, ox, oy, res, x, y, yaw, half_length, half_width,
                                True)
    if unknown:
        return math.nan, math.nan
    return lo, hi


@njit
def box_max(elevation: np.ndarray, ox: float, oy: float, res: float, x: float, y: float,
            yaw: float, half_length: float, half_width: float, unknown_blocks: bool) -> float:
    """Highest terrain [m] under a box; +inf if it covers unknown cells and they block."""
    _, hi, unknown = box_cells(elevation, ox, oy, res, x, y, yaw, half_length, half_width,
                               unknown_blocks)
    if unknown and unknown_blocks:
        return math.inf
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


@njit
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
