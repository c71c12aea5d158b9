"""The strip a step down hides below its edge is the lower tread; wider gaps stay unknown."""

import numpy as np

from protocol.mapfile import GridMap
from runtime.mapping.shadows import fill_shadows


def test_a_short_shadow_below_a_step_down_takes_the_lower_height():
    elevation = np.zeros((5, 20), np.float32)
    elevation[:, :8] = 0.06  # the upper tread
    elevation[:, 8:10] = np.nan  # hidden below its edge (2 cells)
    elevation[:, 12:14] = 0.1  # a box
    elevation[:, 14:19] = np.nan  # behind it: 5 cells, too wide
    elevation[2, 0] = np.nan  # at the map's edge: open along its row, closed along its column
    grid = GridMap(elevation=elevation, resolution=0.01, origin=np.zeros(2),
                   variance=np.full((5, 20), 1e-5, np.float32))
    filled = fill_shadows(grid, max_cells=3)
    assert np.allclose(filled.elevation[:, 8:10], 0.0)  # the lower tread, not 6 cm
    assert np.isnan(filled.elevation[:, 14:19]).all()
    assert filled.elevation[2, 0] == np.float32(0.06)
    assert np.allclose(filled.variance[:, 8:10], 1e-5)
    assert np.isnan(grid.elevation[:, 8]).all()  # the input is left alone
