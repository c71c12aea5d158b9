"""Closed loop: the simulated NAO walks the thesis' experiments (Ch. 5.2-5.3) with their
hand-written footsteps, driven by runtime's walking controller (lockstep, DIRECT)."""

from pathlib import Path

import numpy as np
import pytest

from protocol.scenario import load_scenario
from robot_sim.closed_loop import run_closed_loop, write_plot

SCENARIO_DIR = Path(__file__).resolve().parents[2] / "config" / "scenarios"
SCENARIOS = ["flat-10-steps", "simple-staircase-2cm", "simple-staircase-3cm",
             "simple-staircase-4cm", "multiple-staircases-up", "multiple-staircases-down"]

POSITION_TOLERANCE = 0.01  # [m]
YAW_TOLERANCE = 3.0  # [deg]
TILT_LIMIT = 10.0  # [deg]


@pytest.mark.slow
@pytest.mark.parametrize("name", SCENARIOS)
def test_nao_executes_the_footsteps(name, tmp_path):
    scenario = load_scenario(SCENARIO_DIR / f"{name}.toml")
    result = run_closed_loop(scenario)
    write_plot(result, tmp_path / "closed_loop.png")
    assert not result.fell, result.fall_reason
    assert result.finished
    assert result.max_torso_tilt_deg < TILT_LIMIT
    assert len(result.landings) == len(scenario.footsteps) == result.steps_planned
    for landing in result.landings:
        assert landing.position_error < POSITION_TOLERANCE, landing
        assert landing.yaw_error_deg < YAW_TOLERANCE, landing
    # it really went somewhere: the last footholds are where the scenario ends
    last = {s.side: s for s in scenario.footsteps}
    for side, step in last.items():
        measured = [lnd.measured for lnd in result.landings if lnd.side == side][-1]
        assert np.allclose(measured[:3], [step.x, step.y, step.z], atol=POSITION_TOLERANCE)
    assert (tmp_path / "closed_loop.png").stat().st_size > 10_000
