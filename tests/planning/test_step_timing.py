"""One step timing: the capability's [timing], stamped on every plan, run by the gait and the sim."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from protocol.errors import ConfigError
from protocol.scenario import parse_scenario
from robot_sim.daemon import SimDaemonConfig
from runtime.capability import SHIPPED, StepTiming, load_capability
from runtime.config import load_config
from runtime.daemons.gait import GaitDaemonConfig
from runtime.gait.acceptance import PlanLimits, PlanRefused, validate_plan
from runtime.gait.params import TimingParams
from runtime.planning.config import load_planning
from runtime.planning.model import Goal
from runtime.planning.plan_message import plan_message
from runtime.planning.planner import Planner

FLAT = parse_scenario({"name": "flat", "robot": {"start": [0, 0, 0]},
                       "goal": {"position": [0.3, 0.0]}, "map": {"source": "ground-truth"}})


def test_the_shipped_files_run_the_capability_timing():
    """Else the gait daemon refuses every plan the planner daemon sends."""
    contract = load_capability().timing
    gait = load_config(GaitDaemonConfig, "config/gait.toml").controller.gait.timing
    sim = load_config(SimDaemonConfig, "config/sim.toml").physics
    assert (gait.single_support, gait.double_support) == (contract.single_support,
                                                          contract.double_support)
    assert gait.control_period == contract.control_period == sim.control_period


@pytest.fixture(scope="module")
def result():
    setup = load_planning("config/planner.toml", ["feasibility.flatness_tolerance=0.0"])
    planner = Planner(FLAT.rasterise(), setup.config, setup.capability)
    found = planner.plan(planner.start_stance(0.0, 0.0, 0.0), Goal(0.3, 0.0, 0.1), seed=0)
    assert found.ok
    return found, setup.config.foot


def test_a_plan_carries_the_timing_it_is_given_and_the_gait_checks_it(result):
    found, foot = result
    slower = StepTiming(single_support=0.32, double_support=0.20)
    plan = plan_message(found, foot, plan_id="p", timing=slower)
    assert (plan.t_ss, plan.t_ds) == (0.32, 0.20) and plan.t_s == pytest.approx(0.52)
    s = plan.start
    left = np.array([s.left.x, s.left.y, s.left.z, s.left.yaw])
    right = np.array([s.right.x, s.right.y, s.right.z, s.right.yaw])
    runs_slower = TimingParams(single_support=0.32, double_support=0.20)
    validate_plan(plan, left, right, PlanLimits(), runs_slower)  # gait and plan agree
    with pytest.raises(PlanRefused, match=r"t_ss: 0.32 s, the gait runs 0.3 s$"):
        validate_plan(plan, left, right, PlanLimits(), TimingParams())
    default = plan_message(found, foot, plan_id="p")  # the shipped contract's timing
    with pytest.raises(PlanRefused, match=r"capability's \[timing\] says 0.3 s"):
        validate_plan(default, left, right, PlanLimits(), runs_slower)


def test_a_phase_off_the_control_tick_is_a_config_error(tmp_path):
    path = tmp_path / "capability.toml"
    text = re.sub(r"(?m)^single_support = \S+", "single_support = 0.305", SHIPPED.read_text())
    assert "single_support = 0.305" in text
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_capability(path)
    assert info.value.field.endswith("single_support") and str(path) in str(info.value)
    assert dataclasses.asdict(load_capability().timing) == {
        "single_support": 0.30, "double_support": 0.18, "control_period": 0.01}
