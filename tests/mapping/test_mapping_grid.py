"""The circular buffer: moving keeps what stays in the window, clears what enters, copies nothing."""

from __future__ import annotations

import numpy as np
import pytest

from runtime.mapping.grid import ELEVATION, VARIANCE, RawMap


def world_values(raw: RawMap) -> dict[tuple[int, int], float]:
    """Known cells keyed by their world cell index (x, y) [cells]."""
    elev = raw.logical(ELEVATION)
    ox, oy = np.round(raw.origin / raw.resolution).astype(int)
    iy, ix = np.nonzero(np.isfinite(elev))
    return {(int(ox + x), int(oy + y)): float(elev[y, x]) for y, x in zip(iy, ix, strict=True)}


@pytest.mark.parametrize("moves", [[(1, 0)], [(0, -2)], [(3, 2), (-5, 1), (2, -7)],
                                   [(9, 0)], [(12, 12)], [(-4, 3)] * 4])
def test_moving_keeps_cells_by_world_position_and_clears_new_ones(moves) -> None:
    raw = RawMap((8, 10), 0.01, (0.0, 0.0))
    rng = np.random.default_rng(0)
    raw.data[ELEVATION] = rng.normal(size=(8, 10))
    raw.data[VARIANCE] = 1e-5
    for shift in moves:
        before = world_values(raw)
        raw.move_by(*shift)
        after = world_values(raw)
        ox, oy = np.round(raw.origin / raw.resolution).astype(int)
        inside = {k: v for k, v in before.items()
                  if ox <= k[0] < ox + 10 and oy <= k[1] < oy + 8}
        assert after == inside  # nothing else known: the entering cells were cleared


def test_moving_writes_only_the_wrapped_stripes() -> None:
    raw = RawMap((40, 50), 0.01, (0.0, 0.0))
    raw.data[:] = 1.0
    buffer = raw.data
    raw.move_by(2, -3)
    assert raw.data is buffer  # no new grid
    cleared = np.isnan(raw.data[ELEVATION])
    assert cleared.sum() == 2 * 40 + 3 * 50 - 2 * 3  # two columns and three rows


def test_move_to_centres_on_whole_cells() -> None:
    raw = RawMap((100, 100), 0.01, (-0.5, -0.5))
    assert raw.move_to(0.234, -0.111) == (23, -11)
    np.testing.assert_allclose(raw.center, [0.23, -0.11], atol=1e-12)
    assert raw.move_to(0.2349, -0.1149) == (0, 0)
    assert raw.move_to(0.2351, -0.1049) == (1, 1)
