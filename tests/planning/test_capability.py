"""The capability contract: one file, loaded and checked, read by the planner and the gait."""

from __future__ import annotations

import math
import tomllib
import typing
from dataclasses import dataclass, fields, is_dataclass

import numpy as np
import pytest
from planning_helpers import load

from protocol.errors import ConfigError
from runtime.capability import (
    SHIPPED,
    Capability,
    check_plan,
    load_capability,
    step_violation,
)
from runtime.planning import Goal, Planner
from runtime.planning.catalogue import build_catalogue
from runtime.planning.config import load_planning


@dataclass
class Step:
    side: str
    x: float
    y: float
    z: float = 0.0
    yaw: float = 0.0
    swing_height: float | None = None  # [m] apex, where a step states one


LEFT0, RIGHT0 = (0.0, 0.055, 0.0, 0.0), (0.0, -0.055, 0.0, 0.0)


def _keys(cls, prefix=""):
    out = set()
    hints = typing.get_type_hints(cls)  # the sections' classes (annotations are strings)
    for f in fields(cls):
        if is_dataclass(hints[f.name]):
            out |= _keys(hints[f.name], f"{prefix}{f.name}.")
        else:
            out.add(prefix + f.name)
    return out


def _flat(table, prefix=""):
    out = set()
    for key, value in table.items():
        out |= _flat(value, f"{prefix}{key}.") if isinstance(value, dict) else {prefix + key}
    return out


def test_the_shipped_file_loads_states_every_value_and_is_consistent():
    cap = load_capability(SHIPPED)
    with open(SHIPPED, "rb") as handle:
        written = _flat(tomllib.load(handle))
    assert written == _keys(Capability)  # every limit stated in the file, none defaulted
    assert cap.reach.lateral_min <= 0.11 <= cap.reach.lateral_max  # the nominal stance
    assert cap.reach.backward_max < cap.reach.forward_max
    assert cap.swing.length_max >= cap.reach.forward_max  # a long step from beside the other
    # the shipped planner climbs full-width risers: its long step is within reach, and its
    # R1 limit is no looser than what the gait walks up and down
    setup = load_planning("config/planner.toml")
    assert setup.capability == cap
    assert setup.config.catalogue.long_step <= cap.reach.forward_max + 1e-9
    assert cap.height.rise_max <= setup.config.feasibility.dz_max + 1e-9


def test_a_bad_capability_file_is_a_one_line_error_naming_the_key(tmp_path):
    bad = tmp_path / "capability.toml"
    bad.write_text(SHIPPED.read_text().replace("forward_max = 0.17", "forward_max = -0.17"))
    with pytest.raises(ConfigError, match=r"reach.forward_max") as info:
        load_capability(bad)
    assert str(bad) in str(info.value) and "\n" not in str(info.value)
    bad.write_text(SHIPPED.read_text() + "\n[reach2]\nx = 1\n")
    with pytest.raises(ConfigError, match="reach2: unknown key"):
        load_capability(bad)


def test_check_plan_names_the_step_and_the_rule():
    cap = load_capability(SHIPPED)
    walkable = [Step("left", 0.10, 0.055), Step("right", 0.20, -0.055),
                Step("left", 0.30, 0.055), Step("right", 0.30, -0.055)]
    assert check_plan(cap, LEFT0, RIGHT0, walkable) == []
    # the same 17 cm straight step is walkable where it crosses a riser
    assert check_plan(cap, LEFT0, RIGHT0, [Step("left", 0.17, 0.055, z=0.03)]) == []
    cases = {
        "forward_max": [Step("left", 0.25, 0.055)],
        "lateral_min": [Step("left", 0.05, -0.02)],  # crossing under the other foot
        "length_max": [Step("left", 0.10, 0.055), Step("right", 0.27, -0.055)],
        "backward_after_forward_max": [Step("left", 0.17, 0.055, z=0.03),  # up a riser
                                       Step("right", 0.12, -0.055, z=0.03)],
        "turn_reversal": [Step("left", 0.0, 0.055, yaw=math.radians(15)),
                          Step("right", 0.0285, -0.051, yaw=0.0)],
        "rise_max": [Step("left", 0.10, 0.055, z=0.06)],
        "turn_rising_max": [Step("left", 0.10, 0.055, z=0.02, yaw=math.radians(15))],
        "apex_max": [Step("left", 0.08, 0.055, swing_height=0.07)],
        "level_forward_max": [Step("left", 0.17, 0.055)],  # 17 cm on one level
    }
    for rule, steps in cases.items():
        found = check_plan(cap, LEFT0, RIGHT0, steps)
        assert found, rule
        assert found[0].index == len(steps) - 1 and rule in found[0].reason, (rule, found)
        assert str(found[0]).startswith(f"footsteps[{len(steps) - 1}]: ")


def test_the_compiled_rule_and_the_plain_one_agree():
    rules = load_capability(SHIPPED).rules()
    rng = np.random.default_rng(0)
    verdicts = set()
    for _ in range(3000):
        support = np.array([*rng.uniform(-1, 1, 2), rng.uniform(0, 0.04), rng.uniform(-3, 3)])
        swing = support + np.array([*rng.uniform(-0.25, 0.25, 2), rng.uniform(-0.04, 0.04),
                                    rng.uniform(-0.4, 0.4)])
        x, y = support[:2] + rng.uniform(-0.25, 0.25, 2)
        z, yaw = support[2] + rng.uniform(-0.06, 0.06), support[3] + rng.uniform(-0.4, 0.4)
        left = bool(rng.integers(2))
        a = step_violation(support, swing, left, x, y, z, yaw, rules)
        b = step_violation.py_func(support, swing, left, x, y, z, yaw, rules)
        assert a == b
        verdicts.add(a)
    assert len(verdicts) > 5  # the samples exercised several rules


@pytest.mark.parametrize("name", ["obstacle-avoidance", "ordinary-stairs", "full-width-stairs",
                                  "stair-climbing-unknown", "multiple-staircases-up",
                                  "multiple-staircases-down"])
def test_the_shipped_planner_plans_only_what_the_gait_walks(name):
    """One shipped configuration: the thesis' lane staircases and full-width stairs, each plan
    within the capability (the gait daemon's own check accepts it)."""
    from protocol.plan_json import plan_from_document
    from runtime.gait.acceptance import PlanLimits, validate_plan
    from runtime.gait.params import TimingParams
    from runtime.planning.plan_message import result_document

    sc = load(name)
    setup = load_planning("config/planner.toml", ["feasibility.flatness_tolerance=0.0"])
    planner = Planner(sc.rasterise(), setup.config, setup.capability)
    start = planner.start_stance(*sc.start)
    result = planner.plan(start, Goal(*sc.goal_position, sc.goal_radius), seed=0)
    assert result.ok, result.reason
    assert check_plan(setup.capability, start.left, start.right, result.footsteps) == []
    assert max(s.swing_height for s in result.footsteps) <= setup.capability.swing.apex_max
    top = float(sc.ground_height(*sc.goal_position))
    final = result.stance_after(len(result.footsteps))
    assert final.left.z == pytest.approx(top, abs=1e-6) and final.right.z == pytest.approx(top, abs=1e-6)
    plan = plan_from_document(result_document(result, setup.config.foot), plan_id="p")
    validate_plan(plan, start.left.as_array(), start.right.as_array(), PlanLimits(),
                  TimingParams())


def test_the_gait_refuses_a_step_pair_it_cannot_walk():
    from protocol.plan_json import plan_from_document
    from runtime.gait.acceptance import PlanLimits, PlanRefused, validate_plan
    from runtime.gait.params import TimingParams

    doc = {"protocol": "1.0", "status": "ok", "reason": None,
           "foot": {"length": 0.15, "width": 0.075},
           "start": {"left": dict(zip("x y z yaw".split(), LEFT0, strict=True)),
                     "right": dict(zip("x y z yaw".split(), RIGHT0, strict=True))},
           "footsteps": [{"side": "left", "x": 0.17, "y": 0.055, "z": 0.03, "yaw": 0.0,
                          "swing_height": 0.02, "swing": []},
                         {"side": "right", "x": 0.11, "y": -0.055, "z": 0.03, "yaw": 0.0,
                          "swing_height": 0.02, "swing": []}],
           "tree_size": 3, "iterations": 0, "time_ms": 0.0}
    plan = plan_from_document(doc, plan_id="pair")
    with pytest.raises(PlanRefused, match=r"footsteps\[1\]: a backward step right after"):
        validate_plan(plan, np.array(LEFT0), np.array(RIGHT0), PlanLimits(), TimingParams())


def test_the_catalogue_keeps_only_primitives_within_reach():
    setup = load_planning("config/planner.toml")
    planner = Planner(load("flat-10-steps").rasterise(), setup.config, setup.capability)
    full = build_catalogue(setup.config.catalogue)
    kept = planner.checker.catalogue.offsets
    assert len(kept) <= len(full)
    reach = setup.capability.reach
    assert (kept[:, 0] <= reach.forward_max + 1e-9).all()
    assert (kept[:, 1] >= reach.lateral_min - 1e-9).all()
    assert (kept[:, 1] <= reach.lateral_max + 1e-9).all()


# -- the regeneration command -----------------------------------------------------------------

def test_derive_takes_the_largest_value_passing_with_every_smaller_one():
    from robot_sim.commands.capability import FLOOR, derive

    rows = [{"limit": "reach.forward_max", "value": v, "passed": ok}
            for v, ok in ((0.10, True), (0.135, True), (0.17, False), (0.20, True))]
    rows += [{"limit": "height.rise_max", "value": 0.02, "passed": False}]
    found = derive(rows)
    assert found["reach.forward_max"] == pytest.approx(0.135)  # 0.20 passing alone counts not
    assert found["height.rise_max"] == FLOOR["height.rise_max"]
    assert "swing.length_max" not in found  # not swept: kept from the base file


def test_the_sweep_command_writes_a_valid_contract(tmp_path, capsys):
    """One real closed-loop trial (a few seconds): the file it writes loads, keeps the values
    it did not sweep, and records the trial."""
    from runtime.cli import main

    out = tmp_path / "capability.toml"
    assert main(["capability", "sweep", "--out", str(out), "--only",
                 "sequence.turn_reversal"]) == 0
    written, shipped = load_capability(out), load_capability(SHIPPED)
    assert written.reach == shipped.reach and written.swing == shipped.swing
    assert written.height == shipped.height
    log = capsys.readouterr().out
    passed = "sequence.turn_reversal = 1: pass" in log
    # reversals stay refused whatever the short sweep finds: a plan limit (the fall diagnosis)
    assert written.sequence.turn_reversal is False
    assert "#   swept: 1 " in out.read_text()
    assert passed == ("plan limit (the sweep found 1)" in out.read_text())


def test_the_sweep_command_refuses_bad_input(tmp_path, capsys):
    from runtime.cli import main

    assert main(["capability", "sweep", "--out", str(tmp_path / "c.toml"), "--only",
                 "reach.nose"]) == 2
    err = capsys.readouterr().err
    assert "--only" in err and "reach.nose" in err and err.count("\n") == 1
    assert not (tmp_path / "c.toml").exists()


def _recorded_sweep(text: str) -> tuple[dict[str, float], list[dict[str, object]]]:
    """The values of a capability file and the sweep rows recorded in its comments."""
    import re

    values: dict[str, float] = {}
    rows: list[dict[str, object]] = []
    section = key = ""
    for line in text.splitlines():
        if line.startswith("["):
            section = line.strip("[]")
        elif (m := re.match(r"(\w+) = (\S+)", line)):
            key = m.group(1)
            raw = m.group(2)
            values[f"{section}.{key}"] = (1.0 if raw == "true" else 0.0 if raw == "false"
                                          else float(raw)) if section else 0.0
        elif (m := re.match(r"#   swept: (\S+) (pass|FAIL)", line)):
            rows.append({"limit": f"{section}.{key}", "value": float(m.group(1)),
                         "passed": m.group(2) == "pass"})
    return values, rows


def test_the_shipped_contract_is_what_its_recorded_sweeps_give():
    """config/capability.toml is the sweep command's output: every swept limit is the value its
    recorded trials give (the largest passing with every smaller one, no looser than the plan
    limit), so a hand edit of a value, or a plan limit loosened without a sweep, fails here."""
    from robot_sim.commands.capability import PLAN_LIMITS, SWEEPS, derive, within_plan_limits

    values, rows = _recorded_sweep(SHIPPED.read_text())
    assert {row["limit"] for row in rows} == set(SWEEPS)  # every limit was swept
    expected = within_plan_limits(derive(rows))
    for limit, value in expected.items():
        assert values[limit] == pytest.approx(value, abs=1e-4), limit
    for limit, (plan_value, why) in PLAN_LIMITS.items():
        assert values[limit] <= plan_value + 1e-9 and why


def test_the_sweep_writes_the_base_timing_and_holds_the_plan_limits(tmp_path):
    """The file the sweep writes keeps [timing] (what the gait runs, not swept) and writes a
    limit the short sweeps passed beyond its plan limit at the plan limit, saying why."""
    from robot_sim.commands.capability import PLAN_LIMITS, capability_toml

    base = load_capability(SHIPPED)
    rows = [{"limit": "swing.length_max", "value": 0.27, "passed": True,
             "tilt_deg": 2.2, "landing_error_m": 0.002, "steps": "6/6"}]
    out = tmp_path / "c.toml"
    out.write_text(capability_toml(base, {"swing.length_max": 0.275}, rows, "test"))
    written = load_capability(out)
    assert written.timing == base.timing
    assert written.swing.length_max == PLAN_LIMITS["swing.length_max"][0]
    assert "plan limit (the sweep found 0.275)" in out.read_text()
