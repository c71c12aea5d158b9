"""Deterministic fusion (h, h_min, h_max) with neighbourhood weighting, against a brute force."""

from __future__ import annotations

import math

import numpy as np
from scipy.stats import norm

from runtime.mapping.fused import UNCERTAINTY_FACTOR, fuse_kernel, fuse_map
from runtime.mapping.grid import ELEVATION, HVAR_X, HVAR_XY, HVAR_Y, VARIANCE, RawMap

RES = 0.01
HVAR = (RES / 2) ** 2


def raw_map(elevation: np.ndarray, variance: np.ndarray | float, hvar: float = HVAR) -> RawMap:
    raw = RawMap(elevation.shape, RES, (0.0, 0.0))
    raw.data[ELEVATION] = elevation
    raw.data[VARIANCE] = variance
    raw.data[HVAR_X] = hvar
    raw.data[HVAR_Y] = hvar
    raw.data[HVAR_XY] = 0.0
    return raw


def reference_cell(elev: np.ndarray, var: np.ndarray, iy: int, ix: int,
                   hvar: float) -> tuple[float, float, float]:
    """Brute force for an isotropic horizontal variance (elevation_mapping's fuse())."""
    sigma = math.sqrt(hvar)
    semi = (2 * UNCERTAINTY_FACTOR * sigma + math.sqrt(2) * RES) / 2
    vals, lows, highs, weights = [], [], [], []
    for jy in range(elev.shape[0]):
        for jx in range(elev.shape[1]):
            dx, dy = (jx - ix) * RES, (jy - iy) * RES
            if dx * dx + dy * dy > semi * semi or not np.isfinite(elev[jy, jx]):
                continue
            p = [norm.cdf(abs(d) + RES / 2, scale=sigma) - norm.cdf(abs(d) - RES / 2, scale=sigma)
                 for d in (dx, dy)]
            weights.append(max(2 * np.finfo(np.float32).eps, p[0] * p[1]))
            vals.append(elev[jy, jx])
            lows.append(elev[jy, jx] - 2 * math.sqrt(var[jy, jx]))
            highs.append(elev[jy, jx] + 2 * math.sqrt(var[jy, jx]))
    w = np.array(weights)

    def quantile(values: list[float], q: float) -> float:
        uniq = np.unique(values)
        if uniq.size == 1:
            return float(uniq[0])
        mass = np.array([w[np.array(values) == u].sum() for u in uniq])
        prob = (np.cumsum(mass) - mass[0]) / (mass.sum() - mass[0])
        return float(np.interp(q, prob, uniq))

    return float(np.dot(w, vals) / w.sum()), quantile(lows, 0.01), quantile(highs, 0.99)


def test_isolated_cell_keeps_its_height_and_two_sigma_bounds() -> None:
    elev = np.full((7, 7), np.nan)
    elev[3, 3] = 0.12
    fused = fuse_map(raw_map(elev, 4e-6))
    assert fused.elevation[3, 3] == 0.12
    assert fused.lower[3, 3] == 0.12 - 2 * 2e-3
    assert fused.upper[3, 3] == 0.12 + 2 * 2e-3
    assert np.isnan(fused.elevation).sum() == 48


def test_step_is_blurred_by_the_horizontal_variance_as_the_brute_force() -> None:
    rng = np.random.default_rng(1)
    elev = np.where(np.arange(12)[None, :] < 6, 0.0, 0.02) + rng.normal(0, 1e-3, (9, 12))
    elev[2, 4] = np.nan  # a hole in the neighbourhood
    var = rng.uniform(9e-6, 4e-5, elev.shape)
    for hvar in (HVAR, 4 * HVAR):
        fused = fuse_map(raw_map(elev, var, hvar))
        for iy, ix in [(4, 5), (4, 6), (2, 3), (0, 0), (8, 11), (3, 4)]:
            expected = reference_cell(elev, var, iy, ix, hvar)
            got = (fused.elevation[iy, ix], fused.lower[iy, ix], fused.upper[iy, ix])
            np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-12)
    # next to the riser the mean moves towards the other level, but by less than half a step
    fused = fuse_map(raw_map(elev, var))
    assert 0.0 < fused.elevation[4, 5] - elev[4, 5] < 0.01


def test_bounds_contain_the_estimate() -> None:
    rng = np.random.default_rng(2)
    elev = rng.normal(0.0, 0.01, (20, 20))
    elev[rng.random(elev.shape) < 0.2] = np.nan
    fused = fuse_map(raw_map(elev, rng.uniform(9e-6, 9e-4, elev.shape)))
    known = np.isfinite(fused.elevation)
    assert (known == np.isfinite(elev)).all()
    assert (fused.lower[known] <= fused.elevation[known]).all()
    assert (fused.upper[known] >= fused.elevation[known]).all()


def test_compiled_and_python_kernels_agree_with_anisotropic_covariances() -> None:
    rng = np.random.default_rng(3)
    shape = (15, 17)
    elev = rng.normal(0.0, 0.02, shape)
    elev[rng.random(shape) < 0.15] = np.nan
    var = rng.uniform(9e-6, 9e-4, shape)
    hvx = np.where(rng.random(shape) < 0.5, HVAR, rng.uniform(HVAR, 4e-4, shape))
    hvy = np.where(rng.random(shape) < 0.5, HVAR, rng.uniform(HVAR, 4e-4, shape))
    hvxy = np.where(rng.random(shape) < 0.5, 0.0, 0.5 * np.sqrt(hvx * hvy))
    outs = []
    for kernel in (fuse_kernel, fuse_kernel.py_func):
        out = [np.empty(shape) for _ in range(3)]
        kernel(elev, var, hvx, hvy, hvxy, RES, *out)
        outs.append(out)
    for a, b in zip(*outs, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, equal_nan=True)
