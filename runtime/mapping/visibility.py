"""Visibility clean-up by ray tracing (elevation_mapping's ``visibilityCleanup``).

Every cell that fused a point since the last clean-up remembers its lowest
point (+3 sigma) and the sensor position at that time. The ray from the
sensor to that point passes over the cells between them at a known height;
the lowest such ray height per cell is its ``max_height``. A cell whose
estimate lies clearly above a ray that went through it (``h - 3 sigma >
max_height``) and that was not updated during the last scan is not there any
more: it is cleared (an object moved away, a ghost).

To run at 1 Hz without blocking the per-frame updates, the work is split:

1. :meth:`~runtime.mapping.mapper.ElevationMapper.visibility_snapshot`
   copies the few layers needed (fast) and resets the lowest-point layers;
2. :func:`visibility_cleanup` ray-traces the snapshot (pure, GIL released:
   run it in a worker thread while frames keep arriving);
3. :meth:`~runtime.mapping.mapper.ElevationMapper.apply_visibility_cleanup`
   clears the returned cells by world position (the map may have moved
   meanwhile), skipping cells fused again after the snapshot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from runtime.jit import njit
from runtime.mapping.grid import (
    ELEVATION,
    LOWEST_SCAN,
    SENSOR_X,
    SENSOR_Y,
    SENSOR_Z,
    TIME,
    VARIANCE,
)

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class VisibilitySnapshot:
    """The layers the clean-up needs, in logical order, and where they were.

    Attributes:
        layers: Stacked (elevation, variance, time, lowest, sensor x, y, z), (7, ny, nx).
        origin: World (x, y) [m] of logical cell [0, 0] at snapshot time.
        resolution: Cell edge [m].
        scan_time: Time [s] (mapper clock) at which the clean-up is done.
        scanning_duration: Cells fused within this time [s] before ``scan_time`` are kept.
    """

    layers: FloatArray
    origin: FloatArray
    resolution: float
    scan_time: float
    scanning_duration: float


SNAPSHOT_LAYERS = (ELEVATION, VARIANCE, TIME, LOWEST_SCAN, SENSOR_X, SENSOR_Y, SENSOR_Z)


@dataclass(frozen=True)
class CleanupResult:
    """Cells to clear, as logical indices of the snapshot grid.

    Attributes:
        iy: Row indices, shape (K,).
        ix: Column indices, shape (K,).
        origin: World (x, y) [m] of logical cell [0, 0] of the snapshot.
        resolution: Cell edge [m].
        snapshot_time: The snapshot's ``scan_time`` [s].
        max_height: Lowest ray height over each cell [m], NaN where no ray passed.
    """

    iy: npt.NDArray[np.int64]
    ix: npt.NDArray[np.int64]
    origin: FloatArray
    resolution: float
    snapshot_time: float
    max_height: FloatArray


@njit
def max_height_kernel(layers: np.ndarray, origin_x: float, origin_y: float,
                      resolution: float, out: np.ndarray) -> None:
    """Lowest ray height over every cell (NaN where no ray passed), grid_map LineIterator."""
    ny, nx = layers.shape[1], layers.shape[2]
    for iy in range(ny):
        for ix in range(nx):
            out[iy, ix] = math.nan
    for iy in range(ny):
        for ix in range(nx):
            if not (math.isfinite(layers[0, iy, ix]) and math.isfinite(layers[1, iy, ix])):
                continue
            lowest = layers[3, iy, ix]
            if math.isnan(lowest):
                continue
            sx, sy, sz = layers[4, iy, ix], layers[5, iy, ix], layers[6, iy, ix]
            fx = (sx - origin_x) / resolution
            fy = (sy - origin_y) / resolution
            if not (fx >= 0.0 and fx < nx and fy >= 0.0 and fy < ny):
                continue  # the sensor is off the map
            x0, y0 = math.floor(fx), math.floor(fy)
            px = origin_x + (ix + 0.5) * resolution
            py = origin_y + (iy + 0.5) * resolution
            distance = math.sqrt((px - sx) ** 2 + (py - sy) ** 2)
            if not distance > 0.0:
                continue
            slope = (sz - lowest) / distance
            # Bresenham from the sensor cell to this cell (both included)
            dx, dy = abs(ix - x0), abs(iy - y0)
            step_x = 1 if ix >= x0 else -1
            step_y = 1 if iy >= y0 else -1
            cx, cy = x0, y0
            err = dx - dy
            while True:
                qx = origin_x + (cx + 0.5) * resolution
                qy = origin_y + (cy + 0.5) * resolution
                to_cell = distance - math.sqrt((qx - sx) ** 2 + (qy - sy) ** 2)
                ray = lowest + slope * to_cell
                current = out[cy, cx]
                if math.isnan(current) or current > ray:
                    out[cy, cx] = ray
                if cx == ix and cy == iy:
                    break
                e2 = 2 * err
                if e2 > -dy:
                    err -= dy
                    cx += step_x
                if e2 < dx:
                    err += dx
                    cy += step_y


def visibility_cleanup(snapshot: VisibilitySnapshot) -> CleanupResult:
    """Ray-trace a snapshot and return the cells to clear (pure; safe in a worker thread)."""
    layers = snapshot.layers
    max_height = np.empty(layers.shape[1:])
    max_height_kernel(layers, float(snapshot.origin[0]), float(snapshot.origin[1]),
                      snapshot.resolution, max_height)
    elev, var, time = layers[0], layers[1], layers[2]
    with np.errstate(invalid="ignore"):
        old = snapshot.scan_time - time > snapshot.scanning_duration  # NaN time: kept
        known = np.isfinite(elev) & np.isfinite(var)
        seen_through = elev - 3.0 * np.sqrt(var) > max_height
    remove = known & old & np.isfinite(max_height) & seen_through
    iy, ix = np.nonzero(remove)
    return CleanupResult(iy.astype(np.int64), ix.astype(np.int64), snapshot.origin.copy(),
                         snapshot.resolution, snapshot.scan_time, max_height)
