"""Per-cell fusion rules of elevation_mapping, and the three implementations agreeing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from runtime.mapping.config import MappingConfig
from runtime.mapping.fusion import fuse_points, fuse_points_numpy, fuse_points_python
from runtime.mapping.grid import (
    ELEVATION,
    HVAR_X,
    LOWEST_SCAN,
    SENSOR_Z,
    TIME,
    VARIANCE,
    RawMap,
)

CFG = MappingConfig(length_x=0.1, length_y=0.1)  # 10 x 10 cells at 1 cm
SENSOR = np.array([0.0, 0.0, 0.6])
IMPLEMENTATIONS = [fuse_points, fuse_points_numpy, fuse_points_python]


def fresh() -> RawMap:
    return RawMap(CFG.shape, CFG.resolution, (0.0, 0.0))


def cell(raw: RawMap, layer: int) -> float:
    """Value of logical cell [2, 3] (x 0.03..0.04, y 0.02..0.03)."""
    by, bx = raw.buffer_index(np.array(2), np.array(3))
    return float(raw.data[layer, by, bx])


def add(fuse, raw: RawMap, heights: list[float], variances: list[float], t: float) -> None:
    xyz = np.array([[0.035, 0.025, h] for h in heights])
    fuse(raw, xyz, np.array(variances), t, SENSOR, CFG)


@pytest.mark.parametrize("fuse", IMPLEMENTATIONS)
def test_empty_cell_takes_the_measurement(fuse) -> None:
    raw = fresh()
    add(fuse, raw, [0.05], [2e-5], 0.0)
    assert cell(raw, ELEVATION) == 0.05
    assert cell(raw, VARIANCE) == 2e-5
    assert cell(raw, HVAR_X) == pytest.approx((0.01 / 2) ** 2)
    assert np.isnan(cell(raw, TIME))  # as elevation_mapping: only a fusion stamps the cell
    assert np.isfinite(raw.data[ELEVATION]).sum() == 1


@pytest.mark.parametrize("fuse", IMPLEMENTATIONS)
def test_close_measurement_is_kalman_fused(fuse) -> None:
    raw = fresh()
    add(fuse, raw, [0.050], [4e-4], 0.0)
    add(fuse, raw, [0.054], [1e-4], 0.5)  # Mahalanobis 0.004 / sqrt(4e-4) = 0.2
    h = (4e-4 * 0.054 + 1e-4 * 0.050) / 5e-4
    assert cell(raw, ELEVATION) == pytest.approx(h, rel=1e-12)
    assert cell(raw, VARIANCE) == pytest.approx(4e-4 * 1e-4 / 5e-4, rel=1e-12)
    assert cell(raw, TIME) == 0.5
    assert cell(raw, LOWEST_SCAN) == pytest.approx(0.054 + 3 * math.sqrt(1e-4))
    assert cell(raw, SENSOR_Z) == 0.6


@pytest.mark.parametrize("fuse", IMPLEMENTATIONS)
def test_far_points_within_the_scan_higher_replaces_lower_is_ignored(fuse) -> None:
    raw = fresh()
    add(fuse, raw, [0.050, 0.0501], [1e-5, 1e-5], 1.0)  # init, then fuse: time = 1.0
    h0, v0 = cell(raw, ELEVATION), cell(raw, VARIANCE)
    add(fuse, raw, [0.020], [1e-5], 1.0)  # far and lower, same scan: ignored
    assert (cell(raw, ELEVATION), cell(raw, VARIANCE)) == (h0, v0)
    add(fuse, raw, [0.090], [2e-5], 1.0)  # far and higher, same scan: replaces
    assert (cell(raw, ELEVATION), cell(raw, VARIANCE)) == (0.090, 2e-5)


@pytest.mark.parametrize("fuse", IMPLEMENTATIONS)
def test_far_point_on_an_old_cell_adds_multi_height_noise(fuse) -> None:
    raw = fresh()
    add(fuse, raw, [0.050, 0.0501], [1e-5, 1e-5], 0.0)
    v0 = cell(raw, VARIANCE)
    add(fuse, raw, [0.0], [1e-5], 1.0)  # 1 s later > scanning_duration
    assert cell(raw, ELEVATION) == pytest.approx(0.05005)
    assert cell(raw, VARIANCE) == pytest.approx(v0 + CFG.multi_height_noise)


@pytest.mark.parametrize("fuse", IMPLEMENTATIONS)
def test_variance_is_clamped_and_too_uncertain_cells_become_unknown(fuse) -> None:
    raw = fresh()
    add(fuse, raw, [0.05, 0.05], [1e-6, 1e-6], 0.0)
    assert cell(raw, VARIANCE) == CFG.min_variance  # 5e-7 clamped up
    # far points on an old cell: +9e-6 each, 0.5 m away so they stay far as it grows
    add(fuse, raw, [-0.5] * 98, [1e-5] * 98, 1.0)
    assert cell(raw, VARIANCE) == pytest.approx(99 * CFG.min_variance)
    add(fuse, raw, [-0.5] * 2, [1e-5] * 2, 2.0)
    assert math.isinf(cell(raw, VARIANCE))  # above max_variance: unknown
    assert not raw.valid().any()
    add(fuse, raw, [0.0], [1e-5], 3.0)  # the next point starts afresh
    assert (cell(raw, ELEVATION), cell(raw, VARIANCE)) == (0.0, 1e-5)


@pytest.mark.parametrize("fuse", IMPLEMENTATIONS)
def test_points_off_the_map_are_skipped(fuse) -> None:
    raw = fresh()
    xyz = np.array([[-0.001, 0.05, 0.1], [0.05, 0.1, 0.1], [float("nan"), 0.0, 0.0],
                    [0.05, 0.05, 0.2]])
    hits = fuse(raw, xyz, np.full(4, 1e-5), 0.0, SENSOR, CFG)
    assert hits == 1
    assert np.isfinite(raw.data[ELEVATION]).sum() == 1


def test_many_points_in_one_cell_follow_sequential_semantics() -> None:
    """Hand-run of four points in one cell within one frame, in pixel order."""
    heights, variances = [0.050, 0.0502, 0.040, 0.060], [1e-5, 1e-5, 1e-5, 3e-5]
    h, v, t = 0.050, 1e-5, math.nan  # 1: empty -> take
    h, v, t = (v * 0.0502 + 1e-5 * h) / (v + 1e-5), v * 1e-5 / (v + 1e-5), 0.0  # 2: Kalman
    assert abs(0.040 - h) / math.sqrt(v) > 2.5  # 3: far, lower, same scan -> ignored
    assert abs(0.060 - h) / math.sqrt(v) > 2.5  # 4: far, higher, same scan -> replace
    h, v = 0.060, 3e-5
    for fuse in IMPLEMENTATIONS:
        raw = fresh()
        add(fuse, raw, heights, variances, 0.0)
        assert cell(raw, ELEVATION) == pytest.approx(h, rel=1e-12)
        assert cell(raw, VARIANCE) == pytest.approx(v, rel=1e-12)
        assert cell(raw, TIME) == t


def random_cloud(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Points crowding a few cells (many per cell), with outliers above and below."""
    xyz = np.column_stack([rng.uniform(-0.02, 0.12, n), rng.uniform(-0.02, 0.12, n),
                           rng.normal(0.03, 0.004, n)])
    xyz[rng.random(n) < 0.1, 2] += 0.05
    xyz[rng.random(n) < 0.1, 2] -= 0.05
    return xyz, rng.uniform(2e-6, 4e-4, n)


def test_numba_numpy_and_python_implementations_agree_exactly() -> None:
    rng = np.random.default_rng(7)
    cfg = MappingConfig(length_x=0.1, length_y=0.1, increase_height_alpha=0.3)
    maps = []
    for fuse in IMPLEMENTATIONS:
        rng = np.random.default_rng(7)
        raw = RawMap(cfg.shape, cfg.resolution, (0.0, 0.0))
        raw.move_by(3, -4)  # a wrapped buffer, as after motion
        for frame in range(6):
            xyz, var = random_cloud(rng, 3000)
            fuse(raw, xyz, var, 0.01 * (frame // 2), SENSOR + frame, cfg)
        maps.append(raw.data)
    assert np.isfinite(maps[0][ELEVATION]).sum() > 60
    for other in maps[1:]:
        assert np.array_equal(maps[0], other, equal_nan=True)
