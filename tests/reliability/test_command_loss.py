"""The robot's driver when joint commands stop: hold, lower the lifted foot, hand back.

Unit tests of ``robot_sim.command_loss`` (pure), then the same driver in the
pybullet closed loop: the walking controller stopped mid-swing on the 4 cm
staircase, where ramping every joint to the standing posture fell.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from protocol.scenario import load_scenario
from robot_sim import model
from robot_sim.closed_loop import scenario_plan, stance_midpoint
from robot_sim.command_loss import CROUCH_KNEE, CommandLoss, CommandLossParams, DriverMode
from robot_sim.nao import NaoSim
from runtime.gait.controller import WalkingController, simulated_nao_params

ROOT = Path(__file__).resolve().parents[2]
PERIOD_S = 0.01  # [s]
NAMES = model.JOINT_NAMES
LOADED = {"left": 20.0, "right": 20.0}  # [N]
LEFT_LIFTED = {"left": 0.5, "right": 40.0}


def index(name: str) -> int:
    return NAMES.index(name)


def silent_periods(loss: CommandLoss, held: np.ndarray, n: int,
                   feet: dict[str, float]) -> np.ndarray:
    for _ in range(n):
        held = loss.targets(held, feet)
    return held


def driver(**overrides: float) -> CommandLoss:
    return CommandLoss(NAMES, CommandLossParams(**overrides), PERIOD_S)


def test_commands_are_followed_and_nothing_moves_before_the_timeout():
    loss = driver(timeout_s=0.3)
    posture = model.STAND_POSTURE.copy()
    assert loss.accept(posture, posture)
    held = silent_periods(loss, posture, 29, LEFT_LIFTED)  # 0.29 s of silence
    np.testing.assert_array_equal(held, posture)
    assert loss.mode == DriverMode.FOLLOWING and loss.engagements == 0


def test_no_command_ever_is_not_a_loss():
    loss = driver(timeout_s=0.3)  # before any command the robot stands as it was spawned
    held = silent_periods(loss, model.STAND_POSTURE.copy(), 200, LEFT_LIFTED)
    np.testing.assert_array_equal(held, model.STAND_POSTURE)
    assert loss.engagements == 0


def test_after_the_timeout_the_lifted_leg_lengthens_until_its_foot_is_loaded():
    loss = driver(timeout_s=0.3, lower_rate=1.0)
    swing = model.STAND_POSTURE.copy()
    swing[[index("LHipPitch"), index("LKneePitch"), index("LAnklePitch")]] = (-0.8, 1.4, -0.6)
    assert loss.accept(swing, swing)
    held = silent_periods(loss, swing, 30, LEFT_LIFTED)  # 0.30 s: the loss, first period
    assert loss.mode == DriverMode.LOWERING and loss.engagements == 1
    held = silent_periods(loss, held, 20, LEFT_LIFTED)  # 0.2 s more at 1 rad/s
    change = held - swing
    knee = change[index("LKneePitch")]
    assert knee == pytest.approx(-0.21)  # 21 periods of 0.01 rad
    # hip and ankle pitch by half as much each: the sole keeps its attitude
    assert change[index("LHipPitch")] == pytest.approx(-knee / 2)
    assert change[index("LAnklePitch")] == pytest.approx(-knee / 2)
    others = np.delete(change, [index("LHipPitch"), index("LKneePitch"), index("LAnklePitch")])
    assert not np.any(others)  # the standing leg and the arms hold
    touched = loss.targets(held, LOADED)  # the foot carries load: the posture is taken
    np.testing.assert_array_equal(touched, held)
    assert loss.mode == DriverMode.HOLDING
    np.testing.assert_array_equal(silent_periods(loss, touched, 100, LOADED), held)
    # the robot rocks back onto the right foot: the left one comes down further
    rocked = loss.targets(touched, LEFT_LIFTED)
    assert rocked[index("LKneePitch")] == pytest.approx(touched[index("LKneePitch")] - 0.01)
    assert loss.mode == DriverMode.LOWERING and loss.engagements == 1


def test_in_double_support_the_driver_holds():
    loss = driver(timeout_s=0.1)
    posture = model.STAND_POSTURE.copy()
    loss.accept(posture, posture)
    held = silent_periods(loss, posture, 50, LOADED)
    assert loss.mode == DriverMode.HOLDING
    np.testing.assert_array_equal(held, posture)


def test_a_straight_leg_still_in_the_air_makes_the_standing_leg_bend_then_hold():
    loss = driver(timeout_s=0.1, lower_rate=5.0)
    posture = model.STAND_POSTURE.copy()
    loss.accept(posture, posture)
    held = silent_periods(loss, posture, 100, LEFT_LIFTED)  # the foot never finds ground
    assert held[index("LKneePitch")] == pytest.approx(0.0)  # straight
    bend = held[index("RKneePitch")] - posture[index("RKneePitch")]
    assert held[index("RKneePitch")] == pytest.approx(CROUCH_KNEE)  # as far as it goes
    assert held[index("RHipPitch")] - posture[index("RHipPitch")] == pytest.approx(-bend / 2)
    assert held[index("RAnklePitch")] - posture[index("RAnklePitch")] == pytest.approx(-bend / 2)
    assert loss.mode == DriverMode.HOLDING


def test_after_a_loss_only_a_controller_starting_from_the_robot_gets_the_joints_back():
    loss = driver(timeout_s=0.1, rearm_tolerance_rad=0.1)
    swing = model.STAND_POSTURE.copy()
    swing[index("RKneePitch")] = 1.3
    loss.accept(swing, swing)
    held = silent_periods(loss, swing, 200, {"left": 30.0, "right": 0.0})
    held = loss.targets(held, LOADED)
    assert loss.mode == DriverMode.HOLDING
    measured = held + 0.02  # the servos' own error
    assert not loss.accept(swing, measured)  # a controller going on with its swing
    assert not loss.accept(held + 0.3, measured)
    assert loss.refused == 2 and loss.mode == DriverMode.HOLDING
    assert loss.accept(measured, measured)  # a restarted gait holding where it stands
    assert loss.mode == DriverMode.FOLLOWING


def test_refused_while_lowering_even_from_where_the_robot_is():
    loss = driver(timeout_s=0.1)
    posture = model.STAND_POSTURE.copy()
    loss.accept(posture, posture)
    held = silent_periods(loss, posture, 12, LEFT_LIFTED)
    assert loss.mode == DriverMode.LOWERING
    assert not loss.accept(held, held)  # the foot is still in the air: it comes down first


def test_a_zero_timeout_holds_the_last_targets_for_ever():
    loss = driver(timeout_s=0.0)
    posture = model.STAND_POSTURE.copy()
    loss.accept(posture, posture)
    np.testing.assert_array_equal(silent_periods(loss, posture, 500, LEFT_LIFTED), posture)
    assert loss.engagements == 0


def test_stopped_mid_step_up_the_robot_lands_on_the_step_and_stands():
    # the walking controller climbs the 4 cm staircase; at 3.7 s it goes quiet with the
    # left foot in the air over the riser (a ramp of every joint to the standing posture
    # fell in each of 6 such stops); the driver lowers it onto the step
    scenario = load_scenario(ROOT / "config" / "scenarios" / "simple-staircase-4cm.toml")
    params = simulated_nao_params()
    loss = CommandLoss(NAMES, CommandLossParams(), PERIOD_S)
    with NaoSim(scenario) as sim:
        state = sim.read_state()
        controller = WalkingController(scenario_plan(scenario, params, state.q), params,
                                       state.q, stance_midpoint(scenario))
        targets = sim.joint_targets
        while sim.t < 3.7:
            out = controller.tick(state.q, state.imu_quaternion, state.fsr_left,
                                  state.fsr_right, state.gyro)
            assert loss.accept(out.joint_targets, state.q)
            targets = out.joint_targets
            state = sim.step_control(targets)
        assert state.foot_force["left"] < 5.0 < state.foot_force["right"]  # mid-swing
        double_support_from = None
        for k in range(300):  # 3 s without a command
            targets = loss.targets(targets, state.foot_force)
            state = sim.step_control(targets)
            both = min(state.foot_force.values()) > 5.0
            if both and double_support_from is None:
                double_support_from = (k + 1) * PERIOD_S
            elif not both:
                double_support_from = None
        truth = sim.ground_truth()
        assert sim.fall is None
        assert loss.engagements == 1 and loss.mode == DriverMode.HOLDING
        assert double_support_from is not None and double_support_from < 1.5
        assert truth.soles["left"].xyz_yaw()[2] == pytest.approx(0.04, abs=0.005)  # on the step
        assert truth.torso_tilt_deg < 8.0
