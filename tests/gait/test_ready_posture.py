"""The walk-ready posture on the simulated NAO: it bends to the walking height, feet still.

Without it the first plan's prepare phase spent 0.45 s bringing the CoM down
from the posture the simulated NAO spawns in (1.2 cm higher) before the first
step.
"""

from __future__ import annotations

import numpy as np
import pytest

from protocol.scenario import load_scenario
from robot_sim.closed_loop import stance_midpoint
from robot_sim.nao import NaoSim
from runtime.gait.controller import WalkingController, simulated_nao_params
from runtime.gait.plan import FootstepPlan, plan_from_steps
from runtime.gait.ready import ReadyPosture
from runtime.kinematics.ik import WholeBodyIk

SCENARIO = "config/scenarios/flat-10-steps.toml"


def _first_plan(left: np.ndarray, right: np.ndarray) -> FootstepPlan:
    step = right.copy()
    step[0] += 0.05  # [m] the right foot 5 cm ahead: the plan only sets the MPC's start
    return plan_from_steps(left, right, [("right", step)], apex=0.02)


@pytest.fixture(scope="module")
def crouched():
    scenario = load_scenario(SCENARIO)
    params = simulated_nao_params()
    with NaoSim(scenario) as sim:
        state = sim.read_state()
        mid = stance_midpoint(scenario)
        ik = WholeBodyIk(params.kinematics, state.q, mid, params.gait.timing.control_period)
        left, right = ik.sole_pose("left"), ik.sole_pose("right")
        upright = WalkingController(_first_plan(left, right), params, state.q, mid,
                                    heading_rate=0.0)
        soles_before = {s: p.xyz_yaw() for s, p in sim.ground_truth().soles.items()}
        ready = ReadyPosture(params, state.q, mid, left, right)
        ticks = 0
        while not ready.done or ticks < ready.ticks_total + 50:  # and 0.5 s of rest
            state = sim.step_control(ready.tick())
            ticks += 1
            assert not state.fallen
        truth = sim.ground_truth()
        after = WalkingController(_first_plan(left, right), params, state.q, mid,
                                  heading_rate=0.0)
        yield {"ready": ready, "truth": truth, "soles_before": soles_before,
               "upright_prepare_s": -upright.walk_time, "ready_prepare_s": -after.walk_time,
               "seconds": ticks * params.gait.timing.control_period}


def test_the_com_comes_down_to_where_the_mpc_starts(crouched):
    ready, truth = crouched["ready"], crouched["truth"]
    assert ready.com_start[2] - ready.com_goal[2] > 0.01  # the spawn posture is 1.2 cm higher
    assert abs(truth.com[2] - ready.com_goal[2]) < 0.005  # [m] the real CoM, not the model's
    assert crouched["seconds"] < 1.7


def test_the_soles_do_not_move_while_it_bends(crouched):
    for side, before in crouched["soles_before"].items():
        now = crouched["truth"].soles[side].xyz_yaw()
        assert np.hypot(*(now[:2] - before[:2])) < 0.001  # [m]
        assert abs(now[3] - before[3]) < np.radians(0.2)


def test_a_plan_then_starts_without_the_prepare_second(crouched):
    assert crouched["upright_prepare_s"] >= 0.4  # 1.2 cm at the prepare phase's 3 cm/s
    assert crouched["ready_prepare_s"] <= 0.05
