"""Elevation map file (DESIGN 4.1): an ``.npz`` with a height grid.

- ``elevation``: float32 ``[ny, nx]``, metres, NaN = unknown.
- ``resolution``: float, metres per cell.
- ``origin``: float64 ``[2]``, world (x, y) of the outer corner of cell ``[0, 0]``;
  cell ``[iy, ix]`` covers x in ``[ox + ix*res, ox + (ix+1)*res)`` and
  y in ``[oy + iy*res, oy + (iy+1)*res)``.
- optional: ``variance``, ``min``, ``max`` (same shape), ``frame`` (str).
"""

from __future__ import annotations

import os
import zipfile
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from protocol.errors import MapFileError

FloatGrid = npt.NDArray[np.float32]

MAX_CELLS = 50_000_000  # [cells] refuse absurd grids before allocating them


@dataclass
class GridMap:
    """A 2.5D elevation grid in the world (or map) frame.

    Attributes:
        elevation: Heights [m], shape (ny, nx), NaN where unknown.
        resolution: Cell edge length [m].
        origin: World (x, y) [m] of the outer corner of cell [0, 0].
        variance: Optional height variance [m^2] per cell.
        min: Optional lower height bound [m] per cell.
        max: Optional upper height bound [m] per cell.
        frame: Name of the frame the map is expressed in.
    """

    elevation: FloatGrid
    resolution: float
    origin: npt.NDArray[np.float64]
    variance: FloatGrid | None = None
    min: FloatGrid | None = None
    max: FloatGrid | None = None
    frame: str = "world"
    layers: tuple[str, ...] = field(default=("variance", "min", "max"), repr=False)

    def __post_init__(self) -> None:
        self.elevation = np.ascontiguousarray(self.elevation, dtype=np.float32)
        self.origin = np.asarray(self.origin, dtype=np.float64).reshape(2)
        self.resolution = float(self.resolution)
        validate_grid(self)

    @property
    def shape(self) -> tuple[int, int]:
        """Grid shape (ny, nx)."""
        ny, nx = self.elevation.shape
        return int(ny), int(nx)

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """World bounds (x_min, x_max, y_min, y_max) [m]."""
        ny, nx = self.shape
        ox, oy = self.origin
        return ox, ox + nx * self.resolution, oy, oy + ny * self.resolution

    def cell_of(self, x: npt.ArrayLike, y: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Integer cell indices (iy, ix) of world points (may be out of range)."""
        ix = np.floor((np.asarray(x, dtype=np.float64) - self.origin[0]) / self.resolution)
        iy = np.floor((np.asarray(y, dtype=np.float64) - self.origin[1]) / self.resolution)
        return iy.astype(np.int64), ix.astype(np.int64)

    def contains(self, x: float, y: float) -> bool:
        """Whether the world point (x, y) lies on the grid."""
        x_min, x_max, y_min, y_max = self.extent
        return bool(x_min <= x < x_max and y_min <= y < y_max)

    def height_at(self, x: float, y: float) -> float:
        """Height [m] of the cell under (x, y); NaN when unknown or off the map."""
        if not self.contains(x, y):
            return float("nan")
        iy, ix = self.cell_of(x, y)
        return float(self.elevation[int(iy), int(ix)])

    def cell_centers(self) -> tuple[np.ndarray, np.ndarray]:
        """World x [nx] and y [ny] coordinates of the cell centres."""
        ny, nx = self.shape
        xs = self.origin[0] + (np.arange(nx) + 0.5) * self.resolution
        ys = self.origin[1] + (np.arange(ny) + 0.5) * self.resolution
        return xs, ys


def validate_grid(grid: GridMap, source: str = "") -> None:
    """Raise MapFileError unless ``grid`` satisfies DESIGN 4.1."""
    elev = grid.elevation
    if elev.ndim != 2 or elev.shape[0] < 1 or elev.shape[1] < 1:
        raise MapFileError(f"must be a non-empty 2D array, got shape {elev.shape}",
                           field="elevation", source=source)
    if elev.size > MAX_CELLS:
        raise MapFileError(f"{elev.size} cells exceed the limit of {MAX_CELLS}",
                           field="elevation", source=source)
    if np.isinf(elev).any():
        raise MapFileError("contains infinite heights (use NaN for unknown)",
                           field="elevation", source=source)
    if not np.isfinite(grid.resolution) or grid.resolution <= 0.0:
        raise MapFileError(f"must be a positive finite number, got {grid.resolution}",
                           field="resolution", source=source)
    if grid.origin.shape != (2,) or not np.isfinite(grid.origin).all():
        raise MapFileError(f"must be two finite numbers, got {grid.origin}",
                           field="origin", source=source)
    for name in ("variance", "min", "max"):
        layer = getattr(grid, name)
        if layer is None:
            continue
        layer = np.ascontiguousarray(layer, dtype=np.float32)
        setattr(grid, name, layer)
        if layer.shape != elev.shape:
            raise MapFileError(f"shape {layer.shape} differs from elevation {elev.shape}",
                               field=name, source=source)


def load_map(path: str | os.PathLike[str]) -> GridMap:
    """Read a DESIGN 4.1 ``.npz`` map; MapFileError names the problem."""
    source = os.fspath(path)
    try:
        with np.load(source, allow_pickle=False) as data:
            arrays = {key: data[key] for key in data.files}
    except FileNotFoundError:
        raise MapFileError("no such file", source=source) from None
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise MapFileError(f"not a readable .npz map ({exc})", source=source) from None
    for key in ("elevation", "resolution", "origin"):
        if key not in arrays:
            raise MapFileError("missing", field=key, source=source)
    try:
        elevation = np.asarray(arrays["elevation"])
        if elevation.dtype.kind not in "fiu":
            raise MapFileError(f"must be numeric, got {elevation.dtype}",
                               field="elevation", source=source)
        resolution_arr = np.asarray(arrays["resolution"])
        if resolution_arr.size != 1 or resolution_arr.dtype.kind not in "fiu":
            raise MapFileError("must be one number", field="resolution", source=source)
        origin = np.asarray(arrays["origin"])
        if origin.dtype.kind not in "fiu" or origin.size != 2:
            raise MapFileError(f"must be two numbers, got shape {origin.shape}",
                               field="origin", source=source)
        optional: dict[str, np.ndarray | None] = {}
        for name in ("variance", "min", "max"):
            layer = arrays.get(name)
            if layer is not None and np.asarray(layer).dtype.kind not in "fiu":
                raise MapFileError(f"must be numeric, got {layer.dtype}", field=name,
                                   source=source)
            optional[name] = layer
        frame = str(arrays["frame"]) if "frame" in arrays else "world"
        grid = GridMap.__new__(GridMap)
        grid.elevation = np.ascontiguousarray(elevation, dtype=np.float32)
        grid.resolution = float(resolution_arr.reshape(()))
        grid.origin = origin.astype(np.float64).reshape(2)
        grid.variance, grid.min, grid.max = optional["variance"], optional["min"], optional["max"]
        grid.frame = frame
        grid.layers = ("variance", "min", "max")
        validate_grid(grid, source)
    except MapFileError:
        raise
    except (TypeError, ValueError) as exc:
        raise MapFileError(f"malformed map ({exc})", source=source) from None
    return grid


def save_map(path: str | os.PathLike[str], grid: GridMap) -> None:
    """Write ``grid`` as a DESIGN 4.1 ``.npz`` (atomically: temp file then rename)."""
    validate_grid(grid)
    arrays: dict[str, Any] = {
        "elevation": grid.elevation.astype(np.float32),
        "resolution": np.float64(grid.resolution),
        "origin": grid.origin.astype(np.float64),
        "frame": np.str_(grid.frame),
    }
    for name in ("variance", "min", "max"):
        layer = getattr(grid, name)
        if layer is not None:
            arrays[name] = np.asarray(layer, dtype=np.float32)
    target = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(target))
    os.makedirs(directory, exist_ok=True)
    tmp = target + ".tmp.npz"
    np.savez_compressed(tmp, **arrays)  # type: ignore[arg-type]
    os.replace(tmp, target)
