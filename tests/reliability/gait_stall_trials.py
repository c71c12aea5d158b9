"""The walking controller goes quiet at a chosen moment: what the robot's driver makes of it.

One trial (:func:`stall_trial`): the simulated NAO in pybullet walks a plan
under the walking controller (the closed loop of ``robot_sim.closed_loop``);
at ``stop_s`` the controller sends nothing more, and each later control period
runs on what the robot's driver (``robot_sim.command_loss.CommandLoss``, the
same class the simulator daemon runs) makes of the silence. Ground truth
judges the trial: a fall, the torso's tilt, and from when both feet carry
load for good. Used by ``tests/reliability/test_command_loss.py`` and
``bench/faults.py`` (phase ``stalls``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from protocol.scenario import load_scenario
from robot_sim import model
from robot_sim.closed_loop import scenario_plan, stance_midpoint
from robot_sim.command_loss import CommandLoss, CommandLossParams
from robot_sim.nao import NaoSim
from runtime.gait.controller import WalkingController, simulated_nao_params
from runtime.gait.plan import FootstepPlan, plan_from_steps
from runtime.kinematics.ik import WholeBodyIk

ROOT = Path(__file__).resolve().parents[2]
FLAT_WALK = ROOT / "tests" / "reliability" / "flat-walk.toml"
STAIRCASE = ROOT / "config" / "scenarios" / "simple-staircase-4cm.toml"
FLAT_STEP = 0.08  # [m] forward per step of the flat walk
FLAT_STEPS = 6
LOADED_N = 5.0  # [N] a foot carrying this much stands (the simulator's contact flag)


@dataclass(frozen=True)
class StallTrial:
    """What came of one stop.

    Attributes:
        stop_s: When the controller went quiet [s] (simulated time from spawn).
        lifted: The foot in the air at the stop ('' in double support).
        fell: The simulator's fall judgement (ground truth).
        double_support_after_s: From the stop until both feet carried load for good
            [s] (None: not by the end of the trial).
        max_tilt_deg: The torso's largest tilt after the stop (ground truth) [deg].
        final_tilt_deg: Its tilt at the end [deg].
    """

    stop_s: float
    lifted: str
    fell: bool
    double_support_after_s: float | None
    max_tilt_deg: float
    final_tilt_deg: float


def flat_plan(left: np.ndarray, right: np.ndarray, apex: float) -> FootstepPlan:
    """Six 8 cm steps straight ahead from the robot's own soles."""
    steps = []
    for i in range(FLAT_STEPS):
        side = "right" if i % 2 == 0 else "left"
        steps.append((side, ((i + 1) * FLAT_STEP, -0.05 if side == "right" else 0.05, 0.0,
                             0.0)))
    return plan_from_steps(left, right, steps, apex=apex)


def stall_trial(scenario_path: Path, stop_s: float, driver: CommandLossParams,
                after_s: float = 3.0) -> StallTrial:
    """Walk ``scenario_path`` (its footsteps; the flat walk's own plan without any), go
    quiet at ``stop_s``, then ``after_s`` of control periods on the driver alone."""
    scenario = load_scenario(scenario_path)
    params = simulated_nao_params()
    period = params.gait.timing.control_period
    with NaoSim(scenario) as sim:
        loss = CommandLoss(model.JOINT_NAMES, driver, period)
        state = sim.read_state()
        if scenario.footsteps:
            plan = scenario_plan(scenario, params, state.q)
        else:
            ik = WholeBodyIk(params.kinematics, state.q, stance_midpoint(scenario), period)
            plan = flat_plan(ik.sole_pose("left"), ik.sole_pose("right"),
                             params.gait.swing.default_apex)
        controller = WalkingController(plan, params, state.q, stance_midpoint(scenario))
        targets = sim.joint_targets
        while sim.t < stop_s - 1e-9 and not controller.finished and sim.fall is None:
            out = controller.tick(state.q, state.imu_quaternion, state.fsr_left,
                                  state.fsr_right, state.gyro)
            if loss.accept(out.joint_targets, state.q):
                targets = out.joint_targets
            state = sim.step_control(targets)
        lifted = [side for side, force in state.foot_force.items() if force < LOADED_N]
        max_tilt, standing_from = 0.0, None
        periods = round(after_s / period)
        for k in range(periods):
            targets = loss.targets(targets, state.foot_force)
            state = sim.step_control(targets)
            max_tilt = max(max_tilt, sim.ground_truth().torso_tilt_deg)
            if min(state.foot_force.values()) < LOADED_N:
                standing_from = None
            elif standing_from is None:
                standing_from = (k + 1) * period
        return StallTrial(stop_s=stop_s, lifted=lifted[0] if len(lifted) == 1 else "",
                          fell=sim.fall is not None, double_support_after_s=standing_from,
                          max_tilt_deg=max_tilt,
                          final_tilt_deg=sim.ground_truth().torso_tilt_deg)


__all__ = ["FLAT_WALK", "STAIRCASE", "StallTrial", "flat_plan", "stall_trial"]
