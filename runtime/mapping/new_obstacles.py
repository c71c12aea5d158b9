"""An object moved in where the map knew floor: what its face hides takes its height.

A camera sees the face of a box that slid onto floor it mapped before, never
what lies behind it: the cells there keep the floor they had, and a planner
would walk into the box through them. When a point resets an old cell as a new
obstacle (``MappingConfig.new_obstacle_jump``, ``runtime.mapping.fusion``),
the cells in its shadow (along the ray from the sensor through the cell, out to
where that ray comes down to the cell's old height, at most
``new_obstacle_shadow``) that this scan did not measure and that lie lower
take the obstacle's height: the object may reach that far until it is seen.
Where they held the floor the object moved onto (within half the jump of the
raised cell's old height) they take at least ``new_obstacle_hidden_height``
over it (its face may reach above the view: NAO's camera sees a 25 cm box's
face to 13 cm from 0.7 m); cells never seen (a static platform's far part,
first seen from its front) take the height seen.
They are left old (fused before this scan), so the visibility clean-up clears
them once rays pass below them (the object was thinner) and a point much higher
resets them in turn; the rays gathered for the clean-up before the object came
are dropped (they passed where it now stands).

Pure: numpy in, numpy out (the raw map's layers, in place).
"""

from __future__ import annotations

import math

import numpy as np

from runtime.jit import njit
from runtime.mapping.grid import (
    ELEVATION,
    HVAR_X,
    HVAR_XY,
    HVAR_Y,
    LOWEST_SCAN,
    SENSOR_X,
    SENSOR_Y,
    SENSOR_Z,
    TIME,
    VARIANCE,
    RawMap,
)


def stale_cells(raw: RawMap, scan_time: float, scanning_duration: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """(heights [m], cells known and not fused within ``scanning_duration``), buffer order.

    Taken before a frame is fused: :func:`fill_shadows_of_new_obstacles` compares with it.
    """
    data = raw.data
    with np.errstate(invalid="ignore"):
        old = ~(scan_time - data[TIME] <= scanning_duration)  # NaN time: old
    known = np.isfinite(data[ELEVATION]) & np.isfinite(data[VARIANCE])
    return data[ELEVATION].copy(), known & old


@njit
def _fill_kernel(data: np.ndarray, bys: np.ndarray, bxs: np.ndarray, before: np.ndarray,
                 origin_x: float, origin_y: float, resolution: float, start_y: int,
                 start_x: int, sensor: np.ndarray, shadow: float, hidden: float,
                 jump: float, scan_time: float, duration: float, min_hvar: float) -> int:
    ny, nx = data.shape[1], data.shape[2]
    sx, sy, sz = sensor[0], sensor[1], sensor[2]
    step = 0.5 * resolution
    filled = 0
    for n in range(bys.shape[0]):
        by, bx = bys[n], bxs[n]
        h = data[ELEVATION, by, bx]
        h0 = before[by, bx]
        iy = by - start_y
        if iy < 0:
            iy += ny
        ix = bx - start_x
        if ix < 0:
            ix += nx
        px = origin_x + (ix + 0.5) * resolution
        py = origin_y + (iy + 0.5) * resolution
        d = math.sqrt((px - sx) ** 2 + (py - sy) ** 2)
        if not (d > 0.0 and sz > h):
            continue
        # the ray from the sensor over the point's top comes down to the old height here
        length = min(d * (sz - h0) / (sz - h) - d, shadow)
        ux, uy = (px - sx) / d, (py - sy) / d
        variance = data[VARIANCE, by, bx]
        top = max(h, h0 + hidden)  # [m] what the shadow may hold where the old floor was
        k = 1
        while k * step <= length:
            fx = (px + ux * k * step - origin_x) / resolution
            fy = (py + uy * k * step - origin_y) / resolution
            k += 1
            if not (fx >= 0.0 and fx < nx and fy >= 0.0 and fy < ny):
                break
            cy = math.floor(fy) + start_y
            if cy >= ny:
                cy -= ny
            cx = math.floor(fx) + start_x
            if cx >= nx:
                cx -= nx
            ch = data[ELEVATION, cy, cx]
            cv = data[VARIANCE, cy, cx]
            seen = math.isfinite(ch) and math.isfinite(cv)
            if seen and scan_time - data[TIME, cy, cx] <= duration:
                continue  # measured in this scan: what is there
            # the floor the object moved onto, hidden now: the object may be taller than
            # seen; a cell never seen (a static object's own far side) or of another
            # level: the object's height as seen
            fill = top if seen and abs(ch - h0) <= 0.5 * jump else h
            if seen and ch >= fill:
                continue  # as high already
            data[ELEVATION, cy, cx] = fill
            data[VARIANCE, cy, cx] = variance
            data[TIME, cy, cx] = scan_time - 2.0 * duration - 1e-6  # old: clean-up may clear it
            data[HVAR_X, cy, cx] = min_hvar
            data[HVAR_Y, cy, cx] = min_hvar
            data[HVAR_XY, cy, cx] = 0.0
            filled += 1
    return filled


def fill_shadows_of_new_obstacles(raw: RawMap, before: tuple[np.ndarray, np.ndarray],
                                  sensor_position: np.ndarray, scan_time: float,
                                  jump: float, shadow: float, hidden: float,
                                  scanning_duration: float, min_hvar: float) -> int:
    """Give the shadows of the cells this frame raised by more than ``jump`` [m] their height.

    Their height, or (over the floor they hid) ``hidden`` [m] over the old one if more.

    ``before`` is :func:`stale_cells` taken before the frame was fused. Returns the
    cells filled.
    """
    heights, stale = before
    with np.errstate(invalid="ignore"):
        raised = stale & (raw.data[ELEVATION] - heights > jump)
    bys, bxs = np.nonzero(raised)
    if bys.size == 0:
        return 0
    # the rays traced since the last clean-up passed where the object now stands: they
    # say nothing about it (the clean-up would clear it through them)
    for layer in (LOWEST_SCAN, SENSOR_X, SENSOR_Y, SENSOR_Z):
        raw.data[layer].fill(np.nan)
    sensor = np.asarray(sensor_position, dtype=np.float64).reshape(3)
    return int(_fill_kernel(raw.data, bys.astype(np.int64), bxs.astype(np.int64), heights,
                            float(raw.origin[0]), float(raw.origin[1]), raw.resolution,
                            int(raw.start[0]), int(raw.start[1]), sensor, float(shadow),
                            float(hidden), float(jump), float(scan_time),
                            float(scanning_duration),
                            float(min_hvar)))


__all__ = ["fill_shadows_of_new_obstacles", "stale_cells"]
