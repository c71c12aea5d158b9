"""The map's variances grow with the robot's pose uncertainty, never shrink by it."""

import numpy as np
import pytest

from runtime.mapping.config import MappingConfig
from runtime.mapping.grid import HVAR_X, HVAR_Y, VARIANCE
from runtime.mapping.mapper import ElevationMapper
from runtime.mapping.motion import MotionUncertainty
from runtime.mapping.projection import MeasuredPoints


def test_increment_is_the_growth_of_the_position_covariance():
    motion = MotionUncertainty()
    first = np.diag([1e-6, 2e-6, 1e-7, 1e-4, 1e-4, 1e-3])
    assert motion.increment(first).is_zero
    later = first.copy()
    later[0, 0] += 4e-6
    later[1, 1] += 1e-6
    grown = motion.increment(later)
    assert grown.horizontal_x == pytest.approx(4e-6)
    assert grown.horizontal_y == pytest.approx(1e-6)
    assert grown.height == pytest.approx(0.0, abs=1e-15)
    # a filter that became surer adds nothing
    assert motion.increment(first).is_zero
    with pytest.raises(ValueError):
        motion.increment(np.eye(3))


def test_mapper_cells_grow_by_the_increment():
    mapper = ElevationMapper(MappingConfig(length_x=0.5, length_y=0.5, motion="world-fixed"))
    xyz = np.array([[0.0, 0.0, 0.05], [0.1, 0.0, 0.05]])
    mapper.add_points(MeasuredPoints(xyz, np.full(2, 1e-5)),
                      [0.0, 0.0, 0.5], 1.0)
    before_h = np.nanmax(mapper.raw.data[HVAR_X])
    before_v = np.nanmax(mapper.raw.data[VARIANCE])
    mapper.add_motion_uncertainty(1e-6, 3e-6, 2e-6, 0.0)
    assert np.nanmax(mapper.raw.data[HVAR_X]) == pytest.approx(before_h + 3e-6)
    assert np.nanmax(mapper.raw.data[HVAR_Y]) >= 2e-6
    assert np.nanmax(mapper.raw.data[VARIANCE]) == pytest.approx(before_v + 1e-6)
