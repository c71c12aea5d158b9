"""`stairs sim replay`: a stored run's plan walked again, each landing's error split into
support-foot slip and step placement."""

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from robot_sim.closed_loop import Landing
from robot_sim.commands.replay import landing_breakdown
from runtime.cli import main

SCENARIOS = Path(__file__).resolve().parents[2] / "config" / "scenarios"


def test_a_slipped_support_foot_is_told_apart_from_a_misplaced_step():
    left, right = np.array([0.0, 0.05, 0.0, 0.0]), np.array([0.0, -0.05, 0.0, 0.0])
    planned_left = np.array([0.10, 0.05, 0.0, 0.0])
    slip = np.array([0.004, 0.0, 0.0, 0.0])  # the right sole slid 4 mm forward
    # the left foot landed exactly where the plan puts it relative to the (slipped) right sole
    landing = Landing(0, "left", planned_left, planned_left + slip, support=right + slip)
    (row,) = landing_breakdown(left, right, [landing])
    assert row.error == pytest.approx(0.004)
    assert row.support_error == pytest.approx(0.004)
    assert row.placement_error == pytest.approx(0.0, abs=1e-12)


def test_placement_is_measured_in_the_support_soles_frame():
    # the left sole faces +y (yaw 90 deg); the right foot is planned 10 cm ahead of it (+y in
    # the world) and lands 3 mm short of that: -3 mm *forward* for the support sole
    left, right = np.array([0.0, 0.0, 0.0, math.pi / 2]), np.array([0.1, 0.0, 0.0, math.pi / 2])
    planned = np.array([0.1, 0.1, 0.0, math.pi / 2])
    landing = Landing(0, "right", planned, planned - np.array([0.0, 0.003, 0.0, 0.0]),
                      support=left.copy())
    (row,) = landing_breakdown(left, right, [landing])
    assert row.support_error == pytest.approx(0.0, abs=1e-12)
    assert row.placement_forward == pytest.approx(-0.003)
    assert row.placement_lateral == pytest.approx(0.0, abs=1e-12)
    assert row.placement_yaw_deg == pytest.approx(0.0, abs=1e-9)


def _run_dir(tmp_path: Path) -> Path:
    """A run directory as `stairs sim run` leaves it: the scenario and a 4-step plan."""
    run = tmp_path / "run"
    run.mkdir()
    shutil.copy(SCENARIOS / "flat-10-steps.toml", run / "scenario.toml")

    def pose(x, y):
        return {"x": x, "y": y, "z": 0.0, "yaw": 0.0}
    steps = [("left", 0.05, 0.053), ("right", 0.10, -0.053), ("left", 0.15, 0.053),
             ("right", 0.15, -0.053)]
    plan = {"protocol": "1.0", "status": "ok", "reason": None,
            "foot": {"length": 0.15, "width": 0.075},
            "start": {"left": pose(0.0, 0.053), "right": pose(0.0, -0.053)},
            "footsteps": [{"side": side, **pose(x, y), "swing_height": 0.02}
                          for side, x, y in steps]}
    (run / "plan.json").write_text(json.dumps(plan))
    return run


@pytest.mark.slow
def test_replay_walks_the_stored_plan_and_reports_every_landing(tmp_path, capsys):
    code = main(["sim", "replay", str(_run_dir(tmp_path))])
    out = capsys.readouterr().out.strip().splitlines()
    summary = json.loads(out[-1])
    assert code == 0, summary
    assert summary["ok"] and not summary["fell"]
    assert summary["steps_executed"] == summary["steps_planned"] == 4
    assert summary["max_footstep_error_m"] < 0.01
    assert len(out) == 1 + 4 + 1  # header, one row per landing, the JSON summary


def test_replay_refuses_a_directory_without_a_run(tmp_path, capsys):
    assert main(["sim", "replay", str(tmp_path)]) == 2
    assert "scenario.toml" in capsys.readouterr().err
