"""The shipped scenarios: valid, walkable footsteps, and a NAO stands still in each."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from protocol.scenario import Scenario, load_scenario
from robot_sim import model
from robot_sim.nao import NaoSim

SCENARIOS = Path(__file__).resolve().parents[2] / "config" / "scenarios"
THESIS = ["simple-staircase-2cm", "simple-staircase-3cm", "simple-staircase-4cm",
          "multiple-staircases-up", "multiple-staircases-down", "obstacle-avoidance",
          "stair-climbing-unknown"]
ALL = [*THESIS, "flat-10-steps", "ordinary-stairs"]
CATALOGUE_FORWARD = 0.10  # [m] thesis primitives: x in {-6, 0, 6, 8, 10} cm
DZ_MAX = 0.045  # [m]


def _load(name: str) -> Scenario:
    return load_scenario(SCENARIOS / f"{name}.toml")


def _footprint_heights(scenario: Scenario, x: float, y: float, yaw: float) -> np.ndarray:
    """Ground heights under a sole (15 x 7.5 cm) centred at (x, y), every 2.5 mm."""
    u, v = np.meshgrid(np.linspace(-model.FOOT_LENGTH / 2, model.FOOT_LENGTH / 2, 61),
                       np.linspace(-model.FOOT_WIDTH / 2, model.FOOT_WIDTH / 2, 31))
    c, s = math.cos(yaw), math.sin(yaw)
    return scenario.ground_height(x + c * u - s * v, y + s * u + c * v)


def _start_stance(scenario: Scenario) -> dict[str, np.ndarray]:
    x, y, yaw = scenario.start
    half = 0.05 + 0.003  # [m] sole centres at the stand posture (hip offset + sole offset)
    ground = float(scenario.ground_height(x, y))
    return {side: np.array([x - sign * half * math.sin(yaw), y + sign * half * math.cos(yaw),
                            ground, yaw])
            for side, sign in (("left", 1.0), ("right", -1.0))}


@pytest.mark.parametrize("name", ALL)
def test_scenario_loads(name):
    scenario = _load(name)
    assert scenario.name == name
    # the start stance is fully on one level
    for foot in _start_stance(scenario).values():
        np.testing.assert_array_equal(_footprint_heights(scenario, *foot[[0, 1, 3]]), foot[2])


@pytest.mark.parametrize("name", [n for n in ALL if _load(n).footsteps])
def test_footsteps_are_walkable(name):
    """Every foot fully on one level, steps within reach, last stance in the goal."""
    scenario = _load(name)
    forward_max = 0.18 if name == "ordinary-stairs" else CATALOGUE_FORWARD
    feet = _start_stance(scenario)
    last_side = "right"
    for i, step in enumerate(scenario.footsteps):
        assert step.side != last_side, f"footstep[{i}] does not alternate"
        heights = _footprint_heights(scenario, step.x, step.y, step.yaw)
        np.testing.assert_allclose(heights, step.z, atol=1e-12,
                                   err_msg=f"footstep[{i}] is not fully on one level")
        support = feet["right" if step.side == "left" else "left"]
        c, s = math.cos(support[3]), math.sin(support[3])
        dx, dy = step.x - support[0], step.y - support[1]
        forward, lateral = c * dx + s * dy, -s * dx + c * dy
        assert -0.06 - 1e-9 <= forward <= forward_max + 1e-9, f"footstep[{i}] forward {forward}"
        sign = 1.0 if step.side == "left" else -1.0
        assert 0.10 <= sign * lateral <= 0.13, f"footstep[{i}] lateral {lateral}"
        assert abs(step.z - support[2]) <= DZ_MAX
        feet[step.side] = np.array([step.x, step.y, step.z, step.yaw])
        last_side = step.side
    mid = (feet["left"][:2] + feet["right"][:2]) / 2.0
    assert np.linalg.norm(mid - scenario.goal_position) <= scenario.goal_radius


def test_thesis_geometry():
    for cm in (2, 3, 4):
        s = _load(f"simple-staircase-{cm}cm")
        assert max(p.height for p in s.patches) == pytest.approx(cm / 100)
        assert s.ground_height(*s.goal_position) == pytest.approx(cm / 100)
    up = _load("multiple-staircases-up")
    assert sorted({p.height for p in up.patches}) == [0.02, 0.04]
    assert up.ground_height(*up.start[:2]) == 0.0 and up.ground_height(*up.goal_position) == 0.04
    down = _load("multiple-staircases-down")
    assert down.ground_height(*down.start[:2]) == 0.04 and down.ground_height(
        *down.goal_position) == 0.0
    unknown = _load("stair-climbing-unknown")
    assert unknown.map_source == "depth"
    first_riser = min(p.corners()[:, 0].min() for p in unknown.patches)
    assert first_riser - unknown.start[0] == pytest.approx(0.20)
    assert unknown.ground_height(*unknown.goal_position) == max(p.height for p in unknown.patches)
    assert all(p.height <= 0.02 + 1e-9 or p.height == 0.04 for p in unknown.patches)
    obstacle = _load("obstacle-avoidance")
    assert all(p.height > DZ_MAX for p in obstacle.patches)
    # the obstacle blocks the straight line from start to goal
    line = np.linspace(obstacle.start[:2], obstacle.goal_position, 200)
    assert obstacle.ground_height(line[:, 0], line[:, 1]).max() > DZ_MAX
    ordinary = _load("ordinary-stairs")
    xs = sorted(p.corners()[:, 0].min() for p in ordinary.patches)
    assert np.diff(xs) == pytest.approx([0.24, 0.24])
    assert all(p.size[1] >= 0.5 for p in ordinary.patches)  # risers across both feet


@pytest.mark.parametrize("name", ALL)
def test_nao_stands_still_in_scenario(name):
    """Spawned at the start, NAO stands without drifting (5 s here; 60 s in test_nao)."""
    with NaoSim(_load(name)) as sim:
        before = sim.ground_truth()
        for _ in range(500):
            state = sim.step_control(model.STAND_POSTURE)
        after = sim.ground_truth()
        assert not state.fallen
        for side in ("left", "right"):
            moved = after.soles[side].xyz_yaw() - before.soles[side].xyz_yaw()
            assert np.linalg.norm(moved) < 5e-4
        ground = sim.scenario.ground_height(*sim.scenario.start[:2])
        assert after.soles["left"].position[2] == pytest.approx(ground, abs=1e-3)
