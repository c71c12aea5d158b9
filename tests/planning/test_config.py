"""Planner configuration: thesis values as defaults, presets, validation."""

from __future__ import annotations

import itertools
import math

import pytest

from protocol.errors import ConfigError
from runtime.config import load_config
from runtime.planning import PlannerConfig
from runtime.planning.catalogue import build_catalogue


def test_defaults_are_the_thesis_values():
    config = PlannerConfig()
    feas = config.feasibility
    assert (feas.dz_max, feas.h_min, feas.h_max, feas.dh) == (0.045, 0.02, 0.07, 0.01)
    assert config.rrt.alpha == 1.0 and config.goal_radius == 0.10
    assert feas.flatness_tolerance == 0.0 and feas.swing_margin == 0.0
    assert (config.foot.length, config.foot.width) == (0.15, 0.075)


def test_thesis_preset_is_equation_3_2():
    config = load_config(PlannerConfig, None, ["catalogue.preset=thesis"])
    rows = {tuple(round(v, 9) for v in row) for row in build_catalogue(config.catalogue).offsets}
    expected = {(round(x, 9), round(y, 9), round(t, 9)) for x, y, t in itertools.product(
        (-0.06, 0.0, 0.06, 0.08, 0.10), (0.11, 0.12), (0.0, math.pi / 12))}
    assert rows == expected


def test_default_preset_adds_long_steps_set_by_one_value():
    config = load_config(PlannerConfig, None, ["catalogue.long_step=0.2"])
    cat = build_catalogue(config.catalogue)
    assert cat.offsets[:, 0].max() == pytest.approx(0.2)
    thesis = build_catalogue(load_config(PlannerConfig, None,
                                         ["catalogue.preset=thesis"]).catalogue)
    assert {tuple(r) for r in thesis.offsets} <= {tuple(r) for r in cat.offsets}


def test_the_right_foot_mirrors_the_left():
    cat = build_catalogue(PlannerConfig().catalogue)
    left_support = cat.for_support(True)
    assert (left_support[:, 1] < 0).all() and (cat.for_support(False)[:, 1] > 0).all()
    assert (left_support[:, 0] == cat.offsets[:, 0]).all()


@pytest.mark.parametrize("override, field", [
    ("feasibility.h_max=0.01", "h_max"),
    ("feasibility.dz_max=-0.1", "dz_max"),
    ("rrt.exploitation_probability=2", "exploitation_probability"),
    ("algorithm=rrtstar", "algorithm"),
    ("catalogue.preset=nao", "preset"),
])
def test_bad_values_are_refused_naming_the_field(override, field):
    with pytest.raises(ConfigError, match=field):
        load_config(PlannerConfig, None, [override])


def test_depth_map_tolerance_also_relaxes_the_swing_check():
    config = load_config(PlannerConfig, None, ["feasibility.flatness_tolerance=0.007"])
    assert config.feasibility.swing_margin == 0.007
    config = load_config(PlannerConfig, None, ["feasibility.flatness_tolerance=0.007",
                                                "feasibility.swing_tolerance=0.01"])
    assert config.feasibility.swing_margin == 0.01
