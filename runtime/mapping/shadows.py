"""The short occlusion shadows below a step down, filled with the lower tread's height.

Looking down a step from above, the head camera cannot see the lower tread
right at the foot of the riser: the edge of the upper tread hides a strip a
centimetre or two wide (riser height x distance / camera height). Those cells
stay unknown, and a foothold on the lower tread next to the riser then breaks
R2 (unknown cells under the sole). What is hidden there is the lower tread, so a
run of at most ``max_cells`` unknown cells between two known cells, along a row
or a column, takes the lower of the two heights (and their larger variance): a
gap between equal heights is floor, a gap below a down edge is the lower tread.
Wider gaps (behind a box, beyond the view) stay unknown.

Pure: numpy in, numpy out.
"""

from __future__ import annotations

import numpy as np

from protocol.mapfile import GridMap


def _fill_runs(height: np.ndarray, variance: np.ndarray | None, max_cells: int
               ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    """Fill short unknown runs along axis 1; the filled arrays and the filled mask."""
    known = np.isfinite(height)
    ny, nx = height.shape
    index = np.broadcast_to(np.arange(nx), (ny, nx))
    # for each cell: the last known column at or before it, the first at or after it
    before = np.maximum.accumulate(np.where(known, index, -1), axis=1)
    after = np.minimum.accumulate(np.where(known, index, nx)[:, ::-1], axis=1)[:, ::-1]
    filled = ~known & (before >= 0) & (after < nx) & (after - before - 1 <= max_cells)
    h = height.copy()
    v = variance.copy() if variance is not None else None
    rows, cols = np.nonzero(filled)
    lo, hi = before[rows, cols], after[rows, cols]
    h[rows, cols] = np.minimum(height[rows, lo], height[rows, hi])
    if v is not None and variance is not None:
        v[rows, cols] = np.maximum(variance[rows, lo], variance[rows, hi])
    return h, v, filled


def fill_shadows(grid: GridMap, max_cells: int = 3) -> GridMap:
    """A copy of ``grid`` whose short unknown runs (rows, then columns) hold the lower height."""
    rows_h, rows_v, rows_mask = _fill_runs(np.asarray(grid.elevation, np.float64),
                                           None if grid.variance is None else
                                           np.asarray(grid.variance, np.float64), max_cells)
    cols_h, cols_v, cols_mask = _fill_runs(rows_h.T, None if rows_v is None else rows_v.T,
                                           max_cells)
    height = cols_h.T
    mask = rows_mask | cols_mask.T
    variance = None if cols_v is None else cols_v.T

    def bound(layer: np.ndarray | None) -> np.ndarray | None:
        if layer is None:
            return None
        return np.where(mask, height, layer).astype(np.float32)

    return GridMap(elevation=height.astype(np.float32), resolution=grid.resolution,
                   origin=grid.origin.copy(),
                   variance=None if variance is None else variance.astype(np.float32),
                   min=bound(grid.min), max=bound(grid.max), frame=grid.frame)


__all__ = ["fill_shadows"]
