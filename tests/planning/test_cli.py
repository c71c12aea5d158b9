"""`stairs plan` contract (DESIGN 4.3): JSON document, exit codes, one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from plan_validator import violations
from planning_helpers import limits_for, load

from protocol.mapfile import GridMap, save_map
from protocol.plan_json import plan_from_document
from runtime.cli import main
from runtime.planning import PlannerConfig


@pytest.fixture(scope="module")
def obstacle_map(tmp_path_factory):
    path = tmp_path_factory.mktemp("maps") / "obstacle.npz"
    save_map(path, load("obstacle-avoidance").rasterise())
    return str(path)


def _run(capsys, *argv):
    code = main(["plan", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_plan_prints_the_design_document(capsys, obstacle_map):
    code, out, err = _run(capsys, "--map", obstacle_map, "--start", "0,0,0", "--goal", "1.2,0",
                          "--goal-radius", "0.1", "--seed", "3", "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert set(doc) == {"protocol", "status", "reason", "foot", "start", "footsteps",
                        "tree_size", "iterations", "time_ms"}
    assert doc["protocol"].startswith("1.")
    assert doc["status"] == "ok" and doc["reason"] is None
    assert doc["foot"] == {"length": 0.15, "width": 0.075}
    for side, y in (("left", 0.055), ("right", -0.055)):
        assert doc["start"][side] == {"x": 0.0, "y": y, "z": 0.0, "yaw": 0.0}
    assert isinstance(doc["tree_size"], int) and doc["tree_size"] >= len(doc["footsteps"])
    assert isinstance(doc["iterations"], int) and isinstance(doc["time_ms"], float)
    for step in doc["footsteps"]:
        assert set(step) == {"side", "x", "y", "z", "yaw", "swing_height", "swing"}
        assert step["side"] in ("left", "right")
        assert all(len(p) == 3 for p in step["swing"]) and len(step["swing"]) >= 2
        assert step["swing"][-1] == pytest.approx([step["x"], step["y"], step["z"]])
    grid = load("obstacle-avoidance").rasterise()
    assert violations(doc, grid, limits_for(PlannerConfig()), goal=(1.2, 0.0, 0.1)) == []
    plan = plan_from_document(doc, plan_id="cli")  # the protocol reads it back
    assert len(plan.footsteps) == len(doc["footsteps"])


def test_same_seed_same_document(capsys, obstacle_map):
    args = ("--map", obstacle_map, "--start", "0,0,0", "--goal", "1.2,0", "--seed", "5",
            "--json")
    a = json.loads(_run(capsys, *args)[1])
    b = json.loads(_run(capsys, *args)[1])
    assert a["footsteps"] == b["footsteps"]


def test_config_file_and_overrides_apply(capsys, obstacle_map, tmp_path):
    config = tmp_path / "planner.toml"
    config.write_text('[catalogue]\npreset = "thesis"\n')
    code, out, _ = _run(capsys, "--map", obstacle_map, "--start", "0,0,0", "--goal", "1.2,0",
                        "--config", str(config), "--set", "rrt.i_max=20000", "--json")
    assert code == 0
    doc = json.loads(out)
    thesis = load_thesis_limits()
    assert violations(doc, load("obstacle-avoidance").rasterise(), thesis) == []


def load_thesis_limits():
    from runtime.config import load_config
    return limits_for(load_config(PlannerConfig, None, ["catalogue.preset=thesis"]))


def test_no_plan_exits_3_with_a_reason(capsys, obstacle_map):
    code, out, _ = _run(capsys, "--map", obstacle_map, "--start", "0,0,0", "--goal", "1.2,0",
                        "--set", "rrt.i_max=5", "--json")
    assert code == 3
    doc = json.loads(out)
    assert doc["status"] == "failed" and "i_max" in doc["reason"]
    assert doc["footsteps"] == [] and doc["iterations"] == 5


def _bad_input(capsys, *argv):
    code, out, err = _run(capsys, *argv)
    assert code == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err
    return lines[0]


def test_unreadable_map(capsys, tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip file")
    line = _bad_input(capsys, "--map", str(bad), "--start", "0,0,0", "--goal", "1,0", "--json")
    assert "bad.npz" in line
    line = _bad_input(capsys, "--map", str(tmp_path / "missing.npz"), "--start", "0,0,0",
                      "--goal", "1,0", "--json")
    assert "missing.npz" in line


def test_nan_origin(capsys, tmp_path):
    path = tmp_path / "nan_origin.npz"
    np.savez(path, elevation=np.zeros((50, 50), np.float32), resolution=np.float64(0.02),
             origin=np.array([np.nan, 0.0]))
    line = _bad_input(capsys, "--map", str(path), "--start", "0.5,0.5,0", "--goal", "0.6,0.5",
                      "--json")
    assert "origin" in line


def test_start_off_the_map_or_on_unknown_cells(capsys, obstacle_map, tmp_path):
    line = _bad_input(capsys, "--map", obstacle_map, "--start", "5,0,0", "--goal", "1.2,0",
                      "--json")
    assert "--start" in line and "off the map" in line
    grid = load("obstacle-avoidance").rasterise()
    elevation = grid.elevation.copy()
    iy, ix = grid.cell_of(0.0, 0.05)
    elevation[int(iy) - 2:int(iy) + 3, int(ix) - 2:int(ix) + 3] = np.nan
    path = tmp_path / "hole.npz"
    save_map(path, GridMap(elevation=elevation, resolution=grid.resolution, origin=grid.origin))
    line = _bad_input(capsys, "--map", str(path), "--start", "0,0,0", "--goal", "1.2,0",
                      "--json")
    assert "--start" in line and "unknown" in line


def test_goal_off_the_map_and_malformed_options(capsys, obstacle_map):
    line = _bad_input(capsys, "--map", obstacle_map, "--start", "0,0,0", "--goal", "9,9",
                      "--json")
    assert "--goal" in line and "off the map" in line
    line = _bad_input(capsys, "--map", obstacle_map, "--start", "0,0", "--goal", "1,0")
    assert "--start" in line
    line = _bad_input(capsys, "--map", obstacle_map, "--start", "0,0,0", "--goal", "1,nan")
    assert "--goal" in line
    line = _bad_input(capsys, "--map", obstacle_map, "--start", "0,0,0", "--goal", "1.2,0",
                      "--goal-radius", "-1")
    assert "--goal-radius" in line
    line = _bad_input(capsys, "--map", obstacle_map, "--start", "0,0,0", "--goal", "1.2,0",
                      "--set", "feasibility.dz_max=-1")
    assert "dz_max" in line


def test_console_script_bad_input_has_no_traceback(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "runtime.cli", "plan", "--map",
                           str(tmp_path / "none.npz"), "--start", "0,0,0", "--goal", "1,0",
                           "--json"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert "Traceback" not in proc.stderr
    # the error is one line; (the pybullet banner printed when runtime.cli imports the
    # sim command is reported to the lead)
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("stairs plan: error: ") and "none.npz" in last


def test_the_daemon_file_plans_exactly_as_the_daemon(capsys, obstacle_map):
    """`stairs plan --config config/planner.toml` reads the planner daemon's own file (its
    [planner] table, capability and seed) and gives the daemon's plan."""
    from runtime.config import load_config
    from runtime.daemons.planner import PlannerDaemon, PlannerDaemonConfig
    from runtime.planning import Goal, Planner

    exact = "feasibility.flatness_tolerance=0.0"
    uncut = "anytime.time_cap=120.0"  # the iteration budget decides, not a loaded machine's clock
    code, out, err = _run(capsys, "--map", obstacle_map, "--start", "0,0,0", "--goal", "1.2,0",
                          "--config", "config/planner.toml", "--set", exact, "--set", uncut,
                          "--json")
    assert code == 0, err
    doc = json.loads(out)
    config = load_config(PlannerDaemonConfig, "config/planner.toml",
                         ["map_source=file", f"map_file={obstacle_map}", f"planner.{exact}",
                          f"planner.{uncut}"])
    daemon = PlannerDaemon(config, base_dir="config")
    assert daemon.capability is not None
    grid = load("obstacle-avoidance").rasterise()
    planner = Planner(grid, config.planner, daemon.capability)
    result = planner.plan(planner.start_stance(0.0, 0.0, 0.0), Goal(1.2, 0.0, 0.1),
                          seed=config.seed)
    assert result.ok
    assert [(s["side"], s["x"], s["y"], s["z"], s["yaw"]) for s in doc["footsteps"]] == [
        (s.side, s.x, s.y, s.z, s.yaw) for s in result.footsteps]


def test_a_daemon_file_with_a_bad_key_is_refused_naming_it(capsys, obstacle_map, tmp_path):
    bad = tmp_path / "planner.toml"
    bad.write_text(open("config/planner.toml").read().replace("min_frames = 10",
                                                              "min_frame = 10"))
    code, _, err = _run(capsys, "--map", obstacle_map, "--start", "0,0,0", "--goal", "1.2,0",
                        "--config", str(bad), "--json")
    assert code == 2 and "min_frame: unknown key" in err and err.count("\n") == 1
