"""Safe zone (thesis 2.3): unseen cells under and around the feet get the feet's height."""

from __future__ import annotations

import numpy as np
import pytest

from protocol.errors import InputError
from protocol.mapfile import GridMap
from runtime.mapping import SafeZoneConfig, apply_safe_zone

LEFT = (0.0, 0.053, 0.02, 0.0)  # sole centre x, y, z, yaw
RIGHT = (0.0, -0.053, 0.02, 0.0)


def unknown_map() -> GridMap:
    elevation = np.full((100, 100), np.nan, dtype=np.float32)
    elevation[:, 70:] = 0.04  # seen: a step ahead
    elevation[50, 45] = 0.10  # seen: a stray cell inside the zone
    return GridMap(elevation=elevation, resolution=0.01, origin=np.array([-0.5, -0.5]),
                   variance=np.full((100, 100), 1e-5, dtype=np.float32),
                   min=elevation - 0.004, max=elevation + 0.004)


def test_zone_is_filled_at_the_feet_height_and_seen_cells_kept() -> None:
    grid = apply_safe_zone(unknown_map(), LEFT, RIGHT, SafeZoneConfig())
    for x, y in [(0.0, 0.05), (0.07, -0.05), (-0.09, 0.0), (0.14, 0.11)]:
        assert grid.height_at(x, y) == pytest.approx(0.02)
    assert grid.height_at(0.205, 0.0) == pytest.approx(0.04)  # seen, outside the zone
    assert grid.height_at(-0.045, 0.005) == pytest.approx(0.10)  # known cells kept...
    assert np.isnan(grid.height_at(0.17, 0.0)) and np.isnan(grid.height_at(0.0, 0.14))
    assert grid.min is not None and grid.height_at(0.0, 0.0) == grid.min[50, 50]


def test_soles_are_always_written_and_overwrite_is_optional() -> None:
    base = unknown_map()
    base.elevation[55, 50] = 0.3  # a ghost right under the left sole (never in view)
    grid = apply_safe_zone(base, LEFT, RIGHT, SafeZoneConfig())
    assert grid.elevation[55, 50] == pytest.approx(0.02)
    full = apply_safe_zone(base, LEFT, RIGHT, SafeZoneConfig(overwrite_known=True))
    assert full.height_at(-0.045, 0.005) == pytest.approx(0.02)


def test_feet_at_different_heights_fill_by_the_nearer_foot() -> None:
    grid = apply_safe_zone(unknown_map(), (0.0, 0.053, 0.04, 0.0), (0.0, -0.053, 0.0, 0.0),
                           SafeZoneConfig())
    assert grid.height_at(0.0, 0.1) == pytest.approx(0.04)
    assert grid.height_at(0.0, -0.1) == pytest.approx(0.0)


def test_rotated_feet_rotate_the_zone() -> None:
    yaw = np.pi / 2  # facing +y: the zone extends 0.15 m along +y
    left, right = (-0.053, 0.0, 0.0, yaw), (0.053, 0.0, 0.0, yaw)
    grid = apply_safe_zone(unknown_map(), left, right, SafeZoneConfig())
    assert grid.height_at(0.0, 0.14) == pytest.approx(0.0)
    assert np.isnan(grid.height_at(0.14, 0.0))


def test_disabled_or_bad_feet() -> None:
    base = unknown_map()
    assert apply_safe_zone(base, LEFT, RIGHT, SafeZoneConfig(enabled=False)) is base
    with pytest.raises(InputError, match="left_foot"):
        apply_safe_zone(base, (0.0, float("nan"), 0.0, 0.0), RIGHT, SafeZoneConfig())
