"""``stairs map --scenario FILE --out MAP.npz [--frames N]`` with the simulated camera."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

from protocol.mapfile import load_map
from protocol.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "config" / "scenarios" / "stair-climbing-unknown.toml"


def stairs(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "runtime.cli", *args], capture_output=True,
                          text=True, cwd=ROOT, timeout=120)


def test_map_from_simulated_depth_matches_the_scenario(tmp_path: Path) -> None:
    out = tmp_path / "map.npz"
    done = stairs("map", "--scenario", str(SCENARIO), "--out", str(out), "--frames", "5",
                  "--camera-resolution", "qvga")
    assert done.returncode == 0, done.stderr
    grid = load_map(out)
    assert grid.resolution == 0.01 and grid.shape == (400, 400)
    scenario = load_scenario(SCENARIO)
    xs, ys = grid.cell_centers()
    gx, gy = np.meshgrid(xs, ys)
    truth = scenario.ground_height(gx, gy)
    known = np.isfinite(grid.elevation)
    assert known.sum() > 4000
    error = np.abs(grid.elevation - truth)[known]
    assert np.median(error) < 0.003
    # the safe zone covers the feet, which the camera cannot see
    assert grid.height_at(0.0, 0.05) == 0.0 and grid.height_at(0.0, -0.05) == 0.0
    # and the goal on the top step is mapped
    assert abs(grid.height_at(*scenario.goal_position) - 0.04) < 0.005


def test_bad_arguments_exit_2_with_one_line(tmp_path: Path) -> None:
    for args in (["--scenario", "missing.toml", "--out", str(tmp_path / "m.npz")],
                 ["--scenario", str(SCENARIO), "--out", str(tmp_path / "m.npz"), "--frames",
                  "0"],
                 ["--scenario", str(SCENARIO), "--out", str(tmp_path / "m.npz"), "--set",
                  "resolution=-1"]):
        done = stairs("map", *args)
        assert done.returncode == 2
        errors = [line for line in done.stderr.splitlines() if "error" in line]
        assert len(errors) == 1 and "Traceback" not in done.stderr
    assert not (tmp_path / "m.npz").exists()
