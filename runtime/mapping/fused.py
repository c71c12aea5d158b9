"""Raw map -> deterministic map (h, h_min, h_max), as elevation_mapping's ``ElevationMap::fuse``.

For every known cell, the neighbours inside the 95.45% error ellipse of its
horizontal covariance (semi-axes ``2.486 sigma`` plus a ``sqrt(2) res``
margin, ``EllipseIterator``: cell centres inside) are weighted by the
probability mass of the cell's horizontal Gaussian over each neighbour cell
(``Phi((d + res/2)/sigma) - Phi((d - res/2)/sigma)`` per principal axis,
at least ``2 * float_eps``). Then:

- ``h`` = weighted mean of the neighbours' heights;
- ``h_min`` = 1% quantile of the weighted empirical distribution of
  ``h_i - 2 sigma_i``, ``h_max`` = 99% quantile of ``h_i + 2 sigma_i``
  (``WeightedEmpiricalCumulativeDistributionFunction``: smallest value at
  probability 0, largest at 1, linear in between).

The thesis calls these the 95% bounds (+-2 sigma per cell). Unknown cells
stay NaN. The kernel caches the ellipse's offsets and weights while
consecutive cells share one horizontal covariance (nearly always, since every
measurement resets it to the minimum).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from runtime.jit import njit
from runtime.mapping.grid import ELEVATION, HVAR_X, HVAR_XY, HVAR_Y, VARIANCE, RawMap

FloatArray = npt.NDArray[np.float64]

UNCERTAINTY_FACTOR = 2.486  # sqrt(6.18): 95.45% ellipse for 2 degrees of freedom
MINIMAL_WEIGHT = 2.0 * float(np.finfo(np.float32).eps)
LOWER_QUANTILE = 0.01
UPPER_QUANTILE = 0.99
MAX_RADIUS = 31  # [cells] half-size of the largest neighbourhood (larger ellipses truncated)
MAX_ELLIPSE_CELLS = (2 * MAX_RADIUS + 1) ** 2


@dataclass(frozen=True)
class FusedMap:
    """The deterministic map in logical order (DESIGN 4.1 indexing), NaN where unknown.

    Attributes:
        elevation: Height h [m], shape (ny, nx).
        lower: Lower bound h_min [m].
        upper: Upper bound h_max [m].
        variance: Height variance of the raw cell [m^2].
    """

    elevation: FloatArray
    lower: FloatArray
    upper: FloatArray
    variance: FloatArray


@njit
def _normal_cdf(x: float, sigma: float) -> float:
    return 0.5 * math.erfc(-x / (sigma * math.sqrt(2.0)))


@njit
def _weighted_quantile(values: np.ndarray, weights: np.ndarray, n: int,
                       probability: float) -> float:
    """Quantile of the weighted empirical CDF over ``values[:n]`` (sorted in place)."""
    for i in range(1, n):  # insertion sort, the neighbourhood is small
        v, w = values[i], weights[i]
        j = i - 1
        while j >= 0 and values[j] > v:
            values[j + 1] = values[j]
            weights[j + 1] = weights[j]
            j -= 1
        values[j + 1] = v
        weights[j + 1] = w
    m = 0  # merge equal values (std::map keys)
    for i in range(n):
        if m > 0 and values[i] == values[m - 1]:
            weights[m - 1] += weights[i]
        else:
            values[m] = values[i]
            weights[m] = weights[i]
            m += 1
    if m == 1 or probability <= 0.0:
        return values[0]
    if probability >= 1.0:
        return values[m - 1]
    total = 0.0
    for i in range(m):
        total += weights[i]
    adapted = total - weights[0]
    cumulative = -weights[0]
    prev_p = 0.0
    prev_v = values[0]
    for i in range(m):
        cumulative += weights[i]
        p = cumulative / adapted
        if p >= probability:
            if i == 0:
                return values[0]
            return prev_v + (probability - prev_p) * (values[i] - prev_v) / (p - prev_p)
        prev_p = p
        prev_v = values[i]
    return values[m - 1]


@njit
def fuse_kernel(elev: np.ndarray, var: np.ndarray, hvx: np.ndarray, hvy: np.ndarray,
                hvxy: np.ndarray, resolution: float, out_h: np.ndarray, out_lo: np.ndarray,
                out_hi: np.ndarray) -> None:
    """Deterministic fusion of logical-order layers into ``out_*`` (NaN where unknown)."""
    ny, nx = elev.shape
    half = resolution / 2.0
    extension = math.sqrt(2.0) * resolution
    off_x = np.empty(MAX_ELLIPSE_CELLS, np.int64)
    off_y = np.empty(MAX_ELLIPSE_CELLS, np.int64)
    off_w = np.empty(MAX_ELLIPSE_CELLS)
    means = np.empty(MAX_ELLIPSE_CELLS)
    lows = np.empty(MAX_ELLIPSE_CELLS)
    highs = np.empty(MAX_ELLIPSE_CELLS)
    wl = np.empty(MAX_ELLIPSE_CELLS)
    wh = np.empty(MAX_ELLIPSE_CELLS)
    n_off = 0
    key_a, key_b, key_c = math.nan, math.nan, math.nan
    for iy in range(ny):
        for ix in range(nx):
            out_h[iy, ix] = math.nan
            out_lo[iy, ix] = math.nan
            out_hi[iy, ix] = math.nan
            if not (math.isfinite(elev[iy, ix]) and math.isfinite(var[iy, ix])):
                continue
            a, b, c = hvx[iy, ix], hvxy[iy, ix], hvy[iy, ix]
            if not (a == key_a and b == key_b and c == key_c):
                key_a, key_b, key_c = a, b, c
                # eigen-decomposition of [[a, b], [b, c]]
                mid = 0.5 * (a + c)
                rad = math.sqrt(0.25 * (a - c) * (a - c) + b * b)
                lam_max, lam_min = abs(mid + rad), abs(mid - rad)
                rotation = 0.5 * math.atan2(2.0 * b, a - c)
                len_max = 2.0 * UNCERTAINTY_FACTOR * math.sqrt(lam_max) + extension
                len_min = 2.0 * UNCERTAINTY_FACTOR * math.sqrt(lam_min) + extension
                semi_max2 = (0.5 * len_max) ** 2
                semi_min2 = (0.5 * len_min) ** 2
                cr, sr = math.cos(rotation), math.sin(rotation)
                box_x = math.sqrt((len_max * cr) ** 2 + (len_min * sr) ** 2)
                box_y = math.sqrt((len_max * sr) ** 2 + (len_min * cr) ** 2)
                # an unbounded covariance (clamped to infinity) is truncated to the buffer
                rx = MAX_RADIUS if not box_x < MAX_RADIUS * resolution else (
                    int(box_x / resolution) + 1)
                ry = MAX_RADIUS if not box_y < MAX_RADIUS * resolution else (
                    int(box_y / resolution) + 1)
                sd_max, sd_min = math.sqrt(lam_max), math.sqrt(lam_min)
                n_off = 0
                for dy in range(-ry, ry + 1):
                    for dx in range(-rx, rx + 1):
                        px, py = dx * resolution, dy * resolution
                        t0 = cr * px + sr * py
                        t1 = sr * px - cr * py
                        if t0 * t0 / semi_max2 + t1 * t1 / semi_min2 > 1.0:
                            continue
                        if n_off >= MAX_ELLIPSE_CELLS:
                            continue
                        d0 = abs(cr * px - sr * py)  # Eigen::Rotation2D(rotation) * offset
                        d1 = abs(sr * px + cr * py)
                        p0 = _normal_cdf(d0 + half, sd_max) - _normal_cdf(d0 - half, sd_max)
                        p1 = _normal_cdf(d1 + half, sd_min) - _normal_cdf(d1 - half, sd_min)
                        off_x[n_off] = dx
                        off_y[n_off] = dy
                        off_w[n_off] = max(MINIMAL_WEIGHT, p0 * p1)
                        n_off += 1
            n = 0
            sum_w = 0.0
            sum_wh = 0.0
            for k in range(n_off):
                jx, jy = ix + off_x[k], iy + off_y[k]
                if jx < 0 or jx >= nx or jy < 0 or jy >= ny:
                    continue
                h, v = elev[jy, jx], var[jy, jx]
                if not (math.isfinite(h) and math.isfinite(v)):
                    continue
                w = off_w[k]
                sd = math.sqrt(v)
                means[n] = h
                lows[n] = h - 2.0 * sd
                highs[n] = h + 2.0 * sd
                wl[n] = w
                wh[n] = w
                sum_w += w
                sum_wh += w * h
                n += 1
            if n == 0:  # cannot happen (the cell itself is inside), kept as in the C++
                sd = math.sqrt(var[iy, ix])
                out_h[iy, ix] = elev[iy, ix]
                out_lo[iy, ix] = elev[iy, ix] - 2.0 * sd
                out_hi[iy, ix] = elev[iy, ix] + 2.0 * sd
                continue
            mean = sum_wh / sum_w
            if not math.isfinite(mean):
                continue
            out_h[iy, ix] = mean
            out_lo[iy, ix] = _weighted_quantile(lows, wl, n, LOWER_QUANTILE)
            out_hi[iy, ix] = _weighted_quantile(highs, wh, n, UPPER_QUANTILE)


def fuse_map(raw: RawMap) -> FusedMap:
    """The deterministic map of ``raw`` (elevation, 95% bounds, variance) in logical order."""
    elev = np.ascontiguousarray(raw.logical(ELEVATION))
    var = np.ascontiguousarray(raw.logical(VARIANCE))
    hvx = np.ascontiguousarray(raw.logical(HVAR_X))
    hvy = np.ascontiguousarray(raw.logical(HVAR_Y))
    hvxy = np.ascontiguousarray(raw.logical(HVAR_XY))
    out_h, out_lo, out_hi = np.empty_like(elev), np.empty_like(elev), np.empty_like(elev)
    fuse_kernel(elev, var, hvx, hvy, hvxy, raw.resolution, out_h, out_lo, out_hi)
    known = np.isfinite(out_h)
    variance = np.where(known, var, np.nan)
    return FusedMap(out_h, out_lo, out_hi, variance)
