"""Per-cell fusion of height measurements, exactly as elevation_mapping's ``ElevationMap::add``.

For each point, in order, in the cell it falls into:

1. cell unknown (elevation or variance not finite): take the measurement
   (height, variance), horizontal variances = minimum, xy = 0;
2. Mahalanobis distance ``|z - h| / sigma`` above the threshold (evaluated as
   ``(z - h)^2 > threshold^2 sigma^2``: the same test without a square root on
   the per-cell dependency chain):
   - (``new_obstacle_jump`` > 0, not elevation_mapping's) cell not fused within
     the last ``scanning_duration`` and the point higher by more than the jump:
     the cell is taken as unknown (rule 1), its time becoming the scan time:
     an object moved in;
   - cell fused within the last ``scanning_duration`` and the point is lower:
     ignore the point;
   - cell fused within the last ``scanning_duration`` and the point is higher:
     replace (blended with ``increase_height_alpha``, 0 = pure replace);
   - older cell: ``variance += multi_height_noise`` (so that outliers and moved
     objects are forgotten once the variance exceeds ``max_variance``);
3. otherwise a 1D Kalman update ``h = (s2 z + p2 h) / (s2 + p2)``,
   ``s2 = p2 s2 / (p2 + s2)``; the cell's time becomes the scan time, its
   horizontal variances are reset, and the lowest fused point (+3 sigma) with
   the sensor position is kept for the visibility clean-up.

After the whole cloud, ``clean()`` clamps the variances (see grid.py).

Many points per cell in one frame follow **sequential semantics**: each point
sees the cell as left by the previous points of the same cell, in pixel order,
as the C++ loop does. Cells never interact, so only the order *within* a cell
matters. That gives two implementations that agree exactly:

- :func:`fuse_points` - numba kernel: the C++ loop, point by point;
- :func:`fuse_points_numpy` - pure numpy "rounds": points are ranked within
  their cell (stable sort, pixel order kept); round k applies the rule to the
  k-th point of every cell at once (cells in a round are distinct, so the
  vectorised gather/compute/scatter is the sequential result).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from runtime.jit import njit
from runtime.mapping.config import MappingConfig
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
    clean_kernel,
    clean_numpy,
)

FloatArray = npt.NDArray[np.float64]


def fusion_parameters(config: MappingConfig) -> FloatArray:
    """Packed parameters for the kernels (threshold, duration, alpha, noise, min hvar, jump)."""
    return np.array([config.mahalanobis_distance_threshold, config.scanning_duration,
                     config.increase_height_alpha, config.multi_height_noise,
                     config.min_horizontal_variance_value,
                     config.new_obstacle_jump if config.new_obstacle_jump > 0.0 else math.inf])


def _clean_args(config: MappingConfig) -> tuple[float, float, float, float]:
    return (config.min_variance, config.max_variance, config.min_horizontal_variance_value,
            config.max_horizontal_variance)


@njit
def fuse_kernel(xyz: np.ndarray, point_variance: np.ndarray, data: np.ndarray,
                origin_x: float, origin_y: float, resolution: float, start_y: int,
                start_x: int, scan_time: float, sensor: np.ndarray, params: np.ndarray) -> int:
    """Fuse points into ``data`` in order (ElevationMap::add); return how many hit the map."""
    ny, nx = data.shape[1], data.shape[2]
    threshold, duration, alpha, multi_noise, min_hvar, jump = (
        params[0], params[1], params[2], params[3], params[4], params[5])
    threshold2 = threshold * threshold
    hits = 0
    for i in range(xyz.shape[0]):
        fx = (xyz[i, 0] - origin_x) / resolution
        fy = (xyz[i, 1] - origin_y) / resolution
        if not (fx >= 0.0 and fx < nx and fy >= 0.0 and fy < ny):
            continue  # not on the map (NaN included)
        ix = math.floor(fx)
        iy = math.floor(fy)
        hits += 1
        bx = ix + start_x
        if bx >= nx:
            bx -= nx
        by = iy + start_y
        if by >= ny:
            by -= ny
        z = xyz[i, 2]
        pv = point_variance[i]
        h = data[ELEVATION, by, bx]
        v = data[VARIANCE, by, bx]
        dz = z - h
        known = math.isfinite(h) and math.isfinite(v)
        moved_in = (known and dz > jump and dz * dz > threshold2 * v
                    and not scan_time - data[TIME, by, bx] <= duration)
        if not known or moved_in:
            data[ELEVATION, by, bx] = z
            data[VARIANCE, by, bx] = pv
            data[HVAR_X, by, bx] = min_hvar
            data[HVAR_Y, by, bx] = min_hvar
            data[HVAR_XY, by, bx] = 0.0
            if moved_in:  # measured now: the clean-up must not take it for what it replaced
                data[TIME, by, bx] = scan_time
            continue
        if dz * dz > threshold2 * v:  # Mahalanobis |z - h| / sigma > threshold, no sqrt
            recent = scan_time - data[TIME, by, bx] <= duration
            if recent and h > z:
                pass  # lower point within the scan: ignored
            elif recent:
                data[ELEVATION, by, bx] = alpha * h + (1.0 - alpha) * z
                data[VARIANCE, by, bx] = alpha * v + (1.0 - alpha) * pv
            else:
                data[VARIANCE, by, bx] = v + multi_noise
            continue
        lowest = z + 3.0 * math.sqrt(pv)
        stored = data[LOWEST_SCAN, by, bx]
        if math.isnan(stored) or lowest < stored:
            data[LOWEST_SCAN, by, bx] = lowest
            data[SENSOR_X, by, bx] = sensor[0]
            data[SENSOR_Y, by, bx] = sensor[1]
            data[SENSOR_Z, by, bx] = sensor[2]
        data[ELEVATION, by, bx] = (v * z + pv * h) / (v + pv)
        data[VARIANCE, by, bx] = (pv * v) / (pv + v)
        data[TIME, by, bx] = scan_time
        data[HVAR_X, by, bx] = min_hvar
        data[HVAR_Y, by, bx] = min_hvar
        data[HVAR_XY, by, bx] = 0.0
    return hits


def fuse_points(raw: RawMap, xyz: np.ndarray, point_variance: np.ndarray, scan_time: float,
                sensor_position: npt.ArrayLike, config: MappingConfig) -> int:
    """Fuse map-frame points into ``raw`` (numba kernel) then clean; return points on the map."""
    sensor = np.asarray(sensor_position, dtype=np.float64).reshape(3)
    hits = fuse_kernel(np.ascontiguousarray(xyz, dtype=np.float64),
                       np.ascontiguousarray(point_variance, dtype=np.float64), raw.data,
                       float(raw.origin[0]), float(raw.origin[1]), raw.resolution,
                       int(raw.start[0]), int(raw.start[1]), float(scan_time), sensor,
                       fusion_parameters(config))
    clean_kernel(raw.data, *_clean_args(config))
    return int(hits)


def fuse_points_python(raw: RawMap, xyz: np.ndarray, point_variance: np.ndarray,
                       scan_time: float, sensor_position: npt.ArrayLike,
                       config: MappingConfig) -> int:
    """The same loop uncompiled: the straightforward per-point Python implementation."""
    sensor = np.asarray(sensor_position, dtype=np.float64).reshape(3)
    kernel = getattr(fuse_kernel, "py_func", fuse_kernel)
    hits = kernel(np.asarray(xyz, dtype=np.float64), np.asarray(point_variance, np.float64),
                  raw.data, float(raw.origin[0]), float(raw.origin[1]), raw.resolution,
                  int(raw.start[0]), int(raw.start[1]), float(scan_time), sensor,
                  fusion_parameters(config))
    clean_numpy(raw.data, *_clean_args(config))
    return int(hits)


def fuse_points_numpy(raw: RawMap, xyz: np.ndarray, point_variance: np.ndarray,
                      scan_time: float, sensor_position: npt.ArrayLike,
                      config: MappingConfig) -> int:
    """Pure-numpy fusion with the sequential semantics of :func:`fuse_points` (in rounds)."""
    sensor = np.asarray(sensor_position, dtype=np.float64).reshape(3)
    xyz = np.asarray(xyz, dtype=np.float64)
    pvar = np.asarray(point_variance, dtype=np.float64)
    ny, nx = raw.shape
    ix = np.floor((xyz[:, 0] - raw.origin[0]) / raw.resolution)
    iy = np.floor((xyz[:, 1] - raw.origin[1]) / raw.resolution)
    on_map = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
    ix, iy = ix[on_map].astype(np.int64), iy[on_map].astype(np.int64)
    z, pvar = xyz[on_map, 2], pvar[on_map]
    by, bx = raw.buffer_index(iy, ix)
    cell = by * nx + bx
    if cell.size:
        order = np.argsort(cell, kind="stable")  # pixel order kept within a cell
        sorted_cell = cell[order]
        first = np.flatnonzero(np.r_[True, sorted_cell[1:] != sorted_cell[:-1]])
        counts = np.diff(np.r_[first, sorted_cell.size])
        rank = np.arange(sorted_cell.size) - np.repeat(first, counts)
        by_round = order[np.argsort(rank, kind="stable")]
        round_sizes = np.bincount(rank)
        bounds = np.r_[0, np.cumsum(round_sizes)]
        layers = raw.data.reshape(raw.data.shape[0], -1)  # views, buffer order
        for k in range(round_sizes.size):
            sel = by_round[bounds[k]:bounds[k + 1]]
            _fuse_round(layers, cell[sel], z[sel], pvar[sel], scan_time, sensor, config)
    clean_numpy(raw.data, *_clean_args(config))
    return int(cell.size)


def _fuse_round(layers: np.ndarray, cells: np.ndarray, z: np.ndarray, pv: np.ndarray,
                scan_time: float, sensor: np.ndarray, config: MappingConfig) -> None:
    """Apply the per-point rule to distinct cells at once (one point each)."""
    threshold = config.mahalanobis_distance_threshold
    alpha = config.increase_height_alpha
    min_hvar = config.min_horizontal_variance_value
    h = layers[ELEVATION, cells]
    v = layers[VARIANCE, cells]
    known = np.isfinite(h) & np.isfinite(v)
    with np.errstate(invalid="ignore", divide="ignore"):
        dz = z - h
        far = known & (dz * dz > (threshold * threshold) * v)
        recent = scan_time - layers[TIME, cells] <= config.scanning_duration
    jump = config.new_obstacle_jump if config.new_obstacle_jump > 0.0 else np.inf
    with np.errstate(invalid="ignore"):
        moved_in = far & ~recent & (dz > jump)  # an old cell far below: taken as unknown
    known = known & ~moved_in
    far = far & ~moved_in
    replace = far & recent & ~(h > z)
    noise = far & ~recent
    fuse = known & ~far
    empty = ~known

    new_h = h.copy()
    new_v = v.copy()
    new_h[empty], new_v[empty] = z[empty], pv[empty]
    new_h[replace] = alpha * h[replace] + (1.0 - alpha) * z[replace]
    new_v[replace] = alpha * v[replace] + (1.0 - alpha) * pv[replace]
    new_v[noise] = v[noise] + config.multi_height_noise
    hf, vf, zf, pf = h[fuse], v[fuse], z[fuse], pv[fuse]
    new_h[fuse] = (vf * zf + pf * hf) / (vf + pf)
    new_v[fuse] = (pf * vf) / (pf + vf)
    layers[ELEVATION, cells] = new_h
    layers[VARIANCE, cells] = new_v

    reset = empty | fuse
    for layer, value in ((HVAR_X, min_hvar), (HVAR_Y, min_hvar), (HVAR_XY, 0.0)):
        layers[layer, cells[reset]] = value
    fcells = cells[fuse]
    layers[TIME, fcells] = scan_time
    layers[TIME, cells[moved_in]] = scan_time
    lowest = zf + 3.0 * np.sqrt(pf)
    stored = layers[LOWEST_SCAN, fcells]
    lower = np.isnan(stored) | (lowest < stored)
    lcells = fcells[lower]
    layers[LOWEST_SCAN, lcells] = lowest[lower]
    layers[SENSOR_X, lcells] = sensor[0]
    layers[SENSOR_Y, lcells] = sensor[1]
    layers[SENSOR_Z, lcells] = sensor[2]
