"""The whole stack over loopback Zenoh, as a user runs it: `stairs sim run`, `stairs goal`."""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from protocol.scenario import load_scenario
from robot_sim.scenario_run import RunOptions, daemon_specs
from runtime.launch import Stack

HERE = Path(__file__).parent
ROOT = HERE.parents[1]
STAIRS = [sys.executable, "-m", "runtime.cli"]
RERUN = Path(sys.executable).with_name("rerun")


def test_sim_run_climbs_a_step_to_the_goal(tmp_path):
    """DESIGN 4.3: summary.json and run.rrd; the robot reaches the goal on top, upright."""
    out = tmp_path / "run"
    result = subprocess.run([*STAIRS, "sim", "run", "--scenario", str(HERE / "one-step-up.toml"),
                             "--headless", "--out", str(out), "--timeout", "400"],
                            capture_output=True, text=True, timeout=450, cwd=ROOT)
    summary = json.loads((out / "summary.json").read_text())
    for key in ("reached_goal", "fell", "steps_planned", "steps_executed", "max_torso_tilt_deg",
                "max_footstep_error_m", "sim_time_s", "wall_time_s"):
        assert key in summary
    assert summary["plan_status"] == "ok", summary
    assert not summary["fell"], summary
    assert summary["reached_goal"], summary
    assert result.returncode == 0, result.stderr[-2000:]
    assert summary["steps_executed"] == summary["steps_planned"] > 0
    assert summary["final_midpoint"][2] == pytest.approx(0.02, abs=0.006), "standing on top"
    assert summary["max_torso_tilt_deg"] < 10.0
    assert summary["max_footstep_error_m"] < 0.02
    verify = subprocess.run([str(RERUN), "rrd", "verify", str(out / "run.rrd")],
                            capture_output=True, text=True, timeout=120)
    assert verify.returncode == 0, verify.stderr[-1000:]
    printed = subprocess.run([str(RERUN), "rrd", "print", str(out / "run.rrd")],
                             capture_output=True, text=True, timeout=120).stdout
    for entity in ("/world/map", "/world/plan/footsteps", "/world/planner/tree",
                   "/world/robot/skeleton", "/world/robot/com", "/plots/zmp/z"):
        assert entity in printed, f"{entity} missing from the recording"


def test_goal_status_cancel_clients_against_a_running_stack(tmp_path):
    scenario_path = str(HERE / "one-step-up.toml")
    scenario = load_scenario(scenario_path)
    specs = daemon_specs(scenario, RunOptions(scenario=scenario_path, out=str(tmp_path)),
                         tmp_path)
    with Stack(specs, tmp_path / "logs") as stack:
        connect = [a for s in specs for a in ("--connect", s.endpoint)]
        status = subprocess.run([*STAIRS, "status", *connect], capture_output=True, text=True,
                                timeout=60, cwd=ROOT)
        assert status.returncode == 0, status.stdout + status.stderr
        for name in ("sim", "gait", "planner", "viz"):
            assert name in status.stdout
        goal = subprocess.Popen([*STAIRS, "goal", "0.55", "0.0", *connect, "--timeout", "300"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                cwd=ROOT)
        # cancel once executing: the robot finishes the step in the air and stops (the
        # `stairs cancel` process takes a second or two to start: at 0.6-0.8 s a step the
        # cancel is sent at the start of the walk, so that it lands before the last step)
        deadline = time.monotonic() + 300
        seen = ""
        assert goal.stdout is not None
        while time.monotonic() < deadline:
            line = goal.stdout.readline()
            seen += line
            if "executing: step 0" in line or not line:
                break
        cancel = subprocess.run([*STAIRS, "cancel", *connect], capture_output=True, text=True,
                                timeout=60, cwd=ROOT)
        assert cancel.returncode == 0
        rest, err = goal.communicate(timeout=300)
        seen += rest
        stack.check_alive()
    assert "plan " in seen and "steps" in seen, seen + err
    assert "stopped" in seen, seen + err
    assert goal.returncode == 4, "a cancelled goal is not reached"


def test_bad_scenario_is_a_one_line_error(tmp_path):
    bad = tmp_path / "bad.toml"
    text = (HERE / "one-step-up.toml").read_text()
    assert "size = [0.7, 0.25]" in text
    bad.write_text(text.replace("size = [0.7, 0.25]", "size = [-0.7, 0.25]"))
    result = subprocess.run([*STAIRS, "sim", "run", "--scenario", str(bad), "--out",
                             str(tmp_path / "o")], capture_output=True, text=True, timeout=60,
                            cwd=ROOT, env=dict(os.environ))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "patch[0].size" in lines[0], result.stderr
    assert not (tmp_path / "o").exists()
