"""The raw (probabilistic) elevation map: layers in a circular buffer, like grid_map.

All layers live in one array ``data[layer, by, bx]`` in *buffer* order. The
logical cell ``[iy, ix]`` (DESIGN 4.1 indexing: ``iy`` along world y, ``ix``
along world x, ``origin`` = world corner of logical cell ``[0, 0]``) is stored
at buffer cell ``[(sy + iy) % ny, (sx + ix) % nx]`` where ``(sy, sx)`` is the
start index. Moving the map by whole cells shifts the start index and clears
only the rows/columns that wrap around: no copy of the grid per frame.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from runtime.jit import njit

# Layer indices into RawMap.data (elevation_mapping's raw map layers).
ELEVATION = 0  # [m] height estimate
VARIANCE = 1  # [m^2] height variance
HVAR_X = 2  # [m^2] horizontal variance x
HVAR_Y = 3  # [m^2] horizontal variance y
HVAR_XY = 4  # [m^2] horizontal covariance xy
TIME = 5  # [s] scan time of the last fused measurement (since the first frame)
LOWEST_SCAN = 6  # [m] lowest point + 3 sigma fused since the last visibility clean-up
SENSOR_X = 7  # [m] sensor position when LOWEST_SCAN was stored
SENSOR_Y = 8
SENSOR_Z = 9
LAYER_NAMES = ("elevation", "variance", "horizontal_variance_x", "horizontal_variance_y",
               "horizontal_variance_xy", "time", "lowest_scan_point",
               "sensor_x_at_lowest_scan", "sensor_y_at_lowest_scan", "sensor_z_at_lowest_scan")
N_LAYERS = len(LAYER_NAMES)


class RawMap:
    """Probabilistic elevation grid (elevation_mapping's raw map) in a circular buffer.

    Attributes:
        data: Layers in buffer order, float64, shape (N_LAYERS, ny, nx).
        resolution: Cell edge [m].
        origin: World (x, y) [m] of the outer corner of logical cell [0, 0].
        start: Buffer index (sy, sx) of logical cell [0, 0].
    """

    def __init__(self, shape: tuple[int, int], resolution: float,
                 origin: npt.ArrayLike) -> None:
        ny, nx = int(shape[0]), int(shape[1])
        self.data = np.full((N_LAYERS, ny, nx), np.nan)
        self.resolution = float(resolution)
        self._origin0 = np.asarray(origin, dtype=np.float64).reshape(2).copy()
        self._offset = np.zeros(2, dtype=np.int64)  # [cells] moved since creation (x, y)
        self.origin = self._origin0.copy()
        self.start = np.zeros(2, dtype=np.int64)

    @property
    def shape(self) -> tuple[int, int]:
        """Grid shape (ny, nx) [cells]."""
        return int(self.data.shape[1]), int(self.data.shape[2])

    @property
    def center(self) -> npt.NDArray[np.float64]:
        """World (x, y) [m] of the map centre."""
        ny, nx = self.shape
        return self.origin + 0.5 * self.resolution * np.array([nx, ny], dtype=np.float64)

    @property
    def nbytes(self) -> int:
        """Memory held by the layers [bytes]."""
        return int(self.data.nbytes)

    def clear(self) -> None:
        """Forget everything (all cells unknown)."""
        self.data.fill(np.nan)

    def copy(self) -> RawMap:
        """An independent copy (for snapshots handed to another thread)."""
        out = RawMap(self.shape, self.resolution, self._origin0)
        out.data[...] = self.data
        out.start[:] = self.start
        out._offset[:] = self._offset
        out.origin = self.origin.copy()
        return out

    def logical(self, layer: int) -> npt.NDArray[np.float64]:
        """A layer in logical order (a copy): ``out[iy, ix]`` is logical cell [iy, ix]."""
        sy, sx = int(self.start[0]), int(self.start[1])
        return np.roll(self.data[layer], shift=(-sy, -sx), axis=(0, 1))

    def buffer_index(self, iy: np.ndarray, ix: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Buffer indices of logical indices (which must be on the grid)."""
        ny, nx = self.shape
        return (iy + self.start[0]) % ny, (ix + self.start[1]) % nx

    def valid(self) -> npt.NDArray[np.bool_]:
        """Known cells in buffer order (elevation and variance finite, as isValid)."""
        return np.isfinite(self.data[ELEVATION]) & np.isfinite(self.data[VARIANCE])

    def move_by(self, shift_x: int, shift_y: int) -> None:
        """Move the map by whole cells (+x: the window slides towards +x world).

        The cells that leave the window are reused for the ones that enter it and
        cleared; nothing else is touched (grid_map's ``move``).
        """
        ny, nx = self.shape
        self._shift_axis(int(shift_x), axis=1, size=nx)
        self._shift_axis(int(shift_y), axis=0, size=ny)
        self._offset += np.array([shift_x, shift_y], dtype=np.int64)
        # from whole cells, so that many moves do not accumulate rounding errors
        self.origin = self._origin0 + self.resolution * self._offset.astype(np.float64)

    def _shift_axis(self, shift: int, axis: int, size: int) -> None:
        if shift == 0:
            return
        idx = 1 if axis == 1 else 0
        if abs(shift) >= size:
            self.data.fill(np.nan)
            self.start[idx] = (self.start[idx] + shift) % size
            return
        start = int(self.start[idx])
        if shift > 0:  # logical [0, shift) leave; their buffer slots become the new far end
            slots = (start + np.arange(shift)) % size
        else:  # logical [size + shift, size) leave; they become the new near end
            slots = (start + size + np.arange(shift, 0)) % size
        if axis == 1:
            self.data[:, :, slots] = np.nan
        else:
            self.data[:, slots, :] = np.nan
        self.start[idx] = (start + shift) % size

    def move_to(self, center_x: float, center_y: float) -> tuple[int, int]:
        """Move (by whole cells) so that the map centre is nearest to (x, y); return the shift."""
        c = self.center
        shift_x = round((center_x - c[0]) / self.resolution)
        shift_y = round((center_y - c[1]) / self.resolution)
        if shift_x or shift_y:
            self.move_by(shift_x, shift_y)
        return int(shift_x), int(shift_y)


@njit
def clean_kernel(data: np.ndarray, min_variance: float, max_variance: float,
                 min_hvar: float, max_hvar: float) -> None:
    """elevation_mapping's ``clean()``: clamp variances; above the maximum -> infinity (unknown)."""
    ny, nx = data.shape[1], data.shape[2]
    for by in range(ny):
        for bx in range(nx):
            v = data[VARIANCE, by, bx]
            if v < min_variance:
                data[VARIANCE, by, bx] = min_variance
            elif v > max_variance:
                data[VARIANCE, by, bx] = math.inf
            for layer in (HVAR_X, HVAR_Y):
                h = data[layer, by, bx]
                if h < min_hvar:
                    data[layer, by, bx] = min_hvar
                elif h > max_hvar:
                    data[layer, by, bx] = math.inf


def clean_numpy(data: np.ndarray, min_variance: float, max_variance: float,
                min_hvar: float, max_hvar: float) -> None:
    """Vectorised ``clean()`` (same result as :func:`clean_kernel`)."""
    for layer, lo, hi in ((VARIANCE, min_variance, max_variance), (HVAR_X, min_hvar, max_hvar),
                          (HVAR_Y, min_hvar, max_hvar)):
        values = data[layer]
        with np.errstate(invalid="ignore"):
            low = values < lo
            high = values > hi
        values[low] = lo
        values[high] = np.inf
