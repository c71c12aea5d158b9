"""Representative runs of the robustness benchmark (bench/robustness.py), whole stack, shipped configs.

A turn in place to a goal behind the robot, a full-width stair, and a live-clock
run of the default scenario with the daemons started from their shipped
configs. Each is judged as the benchmark judges it: the goal reached, no fall,
every planned step executed, every landing within 1 cm of its plan.

The two lockstep runs are in the default suite (CI). The live-clock run is
marked ``robustness`` and deselected by default: its robot clock is the wall
clock, and under ``pytest -n 2`` the other worker's tests share the two cores
with four daemons, so it measures the host as much as the robot (at load 13 a
0.5 s stall of the simulator stopped one walk: "robot state stopped
arriving"). Run it on a quiet machine: ``pytest -m robustness
tests/integration/test_robustness_representative.py``. CI still walks on the
live clock: tests/reliability/test_planner_kill.py walks a plan live before it
kills the planner.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
RUN_TIMEOUT_S = 420.0  # [s] one run's wall-time limit (the benchmark stops it after that)

pytestmark = [pytest.mark.slow, pytest.mark.timeout(900)]

GOAL_BEHIND = """name = "turn-in-place-goal-behind"
description = "Flat floor; the goal 1 m straight behind the robot: turn in place, then walk"
[robot]
start = [0.0, 0.0, 0.0]
[goal]
position = [-1.0, 0.0]
radius = 0.10
[map]
source = "ground-truth"
resolution = 0.01
"""

# Full-width stair, 1.5 m wide: risers 2, 3 and 2 cm at x = 0.35, 0.65, 0.95 (treads 30 cm),
# the goal on the 7 cm top landing 30 cm past its riser.
FULL_WIDTH_STAIR = """name = "full-width-stair"
description = "Three full-width risers (2, 3, 2 cm), 30 cm treads, goal on the top landing"
[robot]
start = [0.0, 0.0, 0.0]
[goal]
position = [1.25, 0.0]
radius = 0.10
[map]
source = "ground-truth"
resolution = 0.01
[[patch]]
center = [0.5, 0.0]
size = [0.3, 1.5]
height = 0.02
[[patch]]
center = [0.8, 0.0]
size = [0.3, 1.5]
height = 0.05
[[patch]]
center = [1.3, 0.0]
size = [0.7, 1.5]
height = 0.07
"""


@pytest.fixture(scope="module")
def bench():
    """bench/robustness.py: its runs and its verdict, so CI judges as the benchmark does."""
    spec = importlib.util.spec_from_file_location("robustness_bench",
                                                  ROOT / "bench" / "robustness.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["robustness_bench"] = module
    spec.loader.exec_module(module)
    return module


def _explain(run) -> str:
    s = run.summary
    return (f"{run.name}: {run.kinds or 'ok'}; steps {s.get('steps_executed')}/"
            f"{s.get('steps_planned')}, worst landing {s.get('max_footstep_error_m')} m, "
            f"tilt {s.get('max_torso_tilt_deg')} deg, {s.get('reason') or s.get('fall_reason')}"
            f" (logs: {run.directory})")


def _assert_walked(run) -> None:
    s = run.summary
    assert s.get("plan_status") == "ok", _explain(run)
    assert not s["fell"], _explain(run)
    assert s["steps_executed"] == s["steps_planned"] > 0, _explain(run)
    assert s["max_footstep_error_m"] <= 0.01, _explain(run)
    assert s["reached_goal"], _explain(run)
    assert run.ok, _explain(run)


def _lockstep(bench, tmp_path: Path, name: str, text: str):
    directory = tmp_path / name
    directory.mkdir()
    scenario = directory / "scenario.toml"
    scenario.write_text(text)
    run = bench.Run("generated", name, directory, scenario, name)
    return bench.run_lockstep(run, RUN_TIMEOUT_S, keep_recording=False)


def test_turn_in_place_to_a_goal_behind(bench, tmp_path):
    run = _lockstep(bench, tmp_path, "goal-behind", GOAL_BEHIND)
    _assert_walked(run)


def test_full_width_stair(bench, tmp_path):
    run = _lockstep(bench, tmp_path, "full-width-stair", FULL_WIDTH_STAIR)
    _assert_walked(run)
    assert run.summary["final_midpoint"][2] == pytest.approx(0.07, abs=0.006), "on the top"


@pytest.mark.robustness
def test_live_clock_default_scenario_with_the_shipped_daemons(bench, tmp_path):
    run = bench.Run("live", "live", tmp_path, bench.DEFAULT_SCENARIO, "live")
    bench.run_live(run, RUN_TIMEOUT_S, keep_recording=False)
    _assert_walked(run)
    assert run.summary["goal_exit_code"] == 0, _explain(run)
