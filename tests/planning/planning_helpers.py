"""Shared helpers for the planner tests: scenarios, maps, validator limits."""

from __future__ import annotations

import glob
import os

import numpy as np
from plan_validator import Limits

from protocol.mapfile import GridMap
from protocol.scenario import Scenario, load_scenario
from runtime.planning.catalogue import build_catalogue
from runtime.planning.config import PlannerConfig

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SCENARIO_DIR = os.path.join(ROOT, "config", "scenarios")


def scenario_paths() -> list[str]:
    """Every shipped scenario file."""
    return sorted(glob.glob(os.path.join(SCENARIO_DIR, "*.toml")))


def load(name: str) -> Scenario:
    """A shipped scenario by name."""
    return load_scenario(os.path.join(SCENARIO_DIR, f"{name}.toml"))


def limits_for(config: PlannerConfig) -> Limits:
    """Validator limits matching a planner configuration (catalogue included)."""
    feas = config.feasibility
    cat = build_catalogue(config.catalogue)
    return Limits(length=config.foot.length, width=config.foot.width, dz_max=feas.dz_max,
                  tolerance=feas.flatness_tolerance, swing_tolerance=feas.swing_margin,
                  h_min=feas.h_min, h_max=feas.h_max,
                  catalogue=tuple(tuple(map(float, row)) for row in cat.offsets))


def noisy(grid: GridMap, sigma: float, seed: int) -> GridMap:
    """Ground truth plus Gaussian height noise (a stand-in for the map from depth)."""
    rng = np.random.default_rng(seed)
    noise = rng.normal(0.0, sigma, grid.elevation.shape).astype(np.float32)
    return GridMap(elevation=grid.elevation + noise, resolution=grid.resolution,
                   origin=grid.origin)
