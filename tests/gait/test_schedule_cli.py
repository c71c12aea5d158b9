"""Footstep timing, plan input and the offline `stairs gait` command."""

import itertools
import json
import subprocess
import sys

import numpy as np
import pytest

from runtime.gait.params import GaitParams, TimingParams
from runtime.gait.plan import PlanError, plan_from_dict
from runtime.gait.schedule import DOUBLE, LEFT, RIGHT, GaitSchedule
from runtime.swing import LEVEL_TOLERANCE, swing_path
from tests.gait.conftest import stairs_plan

PLAN = {
    "protocol": "1.0", "status": "ok", "reason": None,
    "foot": {"length": 0.15, "width": 0.075},
    "start": {"left": {"x": 0.0, "y": 0.055, "z": 0.0, "yaw": 0.0},
              "right": {"x": 0.0, "y": -0.055, "z": 0.0, "yaw": 0.0}},
    "footsteps": [
        {"side": "left", "x": 0.06, "y": 0.055, "z": 0.0, "yaw": 0.0, "swing_height": 0.02,
         "swing": []},
        {"side": "right", "x": 0.12, "y": -0.055, "z": 0.02, "yaw": 0.1, "swing_height": 0.03,
         "swing": []},
        {"side": "left", "x": 0.12, "y": 0.055, "z": 0.02, "yaw": 0.1, "swing_height": 0.02,
         "swing": []},
    ],
    "tree_size": 3, "iterations": 10, "time_ms": 1.0,
}


def test_thesis_timing_and_support_sequence():
    timing = TimingParams(max_swing_speed=0.0)  # fixed T_s as in the thesis
    schedule = GaitSchedule(plan_from_dict(PLAN, default_apex=0.02), timing)
    first = schedule.swings[0]
    assert first.t_lift == pytest.approx(timing.first_double_support)
    for swing, nxt in zip(schedule.swings, schedule.swings[1:], strict=False):
        assert swing.t_land - swing.t_lift == pytest.approx(0.30)
        assert nxt.t_lift - swing.t_lift == pytest.approx(0.48)  # T_s
    assert schedule.support(first.t_lift + 0.1) == RIGHT
    assert schedule.support(schedule.swings[1].t_lift + 0.1) == LEFT
    assert schedule.support(first.t_land + 0.05) == DOUBLE


def test_swing_is_the_shared_path_and_lands_exactly():
    schedule = GaitSchedule(plan_from_dict(PLAN, default_apex=0.02), TimingParams())
    for swing in schedule.swings:
        for s in (0.1, 0.3, 0.5, 0.8):
            pose, _ = schedule.foot(swing.side, swing.t_lift + s * (swing.t_land - swing.t_lift))
            assert np.allclose(pose, swing_path(swing.start, swing.end, swing.apex, [s])[0])
        pose, velocity = schedule.foot(swing.side, swing.t_land)
        assert np.array_equal(pose, swing.end) and np.all(velocity == 0.0)
    assert schedule.swings[1].apex == 0.03  # the plan's own swing height


def test_long_swings_get_a_longer_single_support_within_the_speed_limit():
    timing = TimingParams()
    schedule = GaitSchedule(stairs_plan(step=0.10), timing)
    for swing in schedule.swings:
        duration = swing.t_land - swing.t_lift
        assert duration >= timing.single_support - 1e-9
        s = np.linspace(0, 1, 201)
        path = swing_path(swing.start, swing.end, swing.apex, s)
        speed = np.linalg.norm(np.diff(path[:, :3], axis=0), axis=1) / (duration / 200)
        level = abs(float(swing.end[2] - swing.start[2])) < LEVEL_TOLERANCE
        limit = (timing.max_level_swing_speed if level and timing.max_level_swing_speed > 0.0
                 else timing.max_swing_speed)
        assert speed.max() <= limit * 1.02
        assert round(duration / timing.control_period, 9).is_integer()


@pytest.mark.parametrize(("change", "field"), [
    (lambda d: d.update(status="failed", reason="no path"), "status"),
    (lambda d: d["footsteps"][1].update(side="middle"), "footsteps[1].side"),
    (lambda d: d["footsteps"][0].update(x=float("nan")), "footsteps[0].x"),
    (lambda d: d["start"].pop("left"), "start.left"),
    (lambda d: d["footsteps"][2].update(swing_height=-0.01), "footsteps[2].swing_height"),
])
def test_bad_plans_name_the_field(change, field):
    document = json.loads(json.dumps(PLAN))
    change(document)
    with pytest.raises(PlanError) as info:
        plan_from_dict(document, default_apex=0.02)
    assert info.value.field == field


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "runtime.cli", "gait", *args],
                          capture_output=True, text=True, timeout=120)


def test_cli_writes_the_trajectory_and_plot(tmp_path):
    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps(PLAN))
    out = tmp_path / "traj.npz"
    result = run_cli("--plan", str(plan), "--out", str(out))
    assert result.returncode == 0, result.stderr
    data = np.load(out)
    n = len(data["t"])
    assert data["com"].shape == (n, 3) and data["zmp"].shape == (n, 3)
    assert data["left_foot"].shape == (n, 4) and data["right_foot"].shape == (n, 4)
    assert set(np.unique(data["support"])) == {0, 1, 2}
    assert np.allclose(data["left_foot"][-1], [0.12, 0.055, 0.02, 0.1])
    assert data["com"][-1, 2] == pytest.approx(0.02 + GaitParams().mpc.com_height, abs=3e-3)
    assert np.all(np.diff(data["t"]) == pytest.approx(0.01))
    assert (tmp_path / "traj.png").stat().st_size > 10_000


@pytest.mark.parametrize(("content", "needle"), [
    ("{not json", "not valid JSON"),
    (json.dumps({**PLAN, "status": "failed", "reason": "goal walled off"}), "status"),
])
def test_cli_bad_input_is_one_line_exit_2(tmp_path, content, needle):
    plan = tmp_path / "plan.json"
    plan.write_text(content)
    out = tmp_path / "traj.npz"
    result = run_cli("--plan", str(plan), "--out", str(out))
    assert result.returncode == 2
    assert needle in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_cli_missing_plan_file(tmp_path):
    result = run_cli("--plan", str(tmp_path / "nope.json"), "--out", str(tmp_path / "t.npz"))
    assert result.returncode == 2 and "no such file" in result.stderr


def test_a_level_swing_may_be_faster_than_one_across_a_riser():
    """max_level_swing_speed: the same 20 cm swing takes longer up a riser than on one level."""
    timing = TimingParams(max_level_swing_speed=0.7)  # the simulated NAO's
    level = GaitSchedule(stairs_plan(step=0.10, riser=0.0), timing)
    rising = GaitSchedule(stairs_plan(step=0.10, riser=0.03), timing)
    longest = {name: max(s.t_land - s.t_lift for s in sched.swings
                         if float(np.hypot(*(s.end[:2] - s.start[:2]))) > 0.15)
               for name, sched in (("level", level), ("rising", rising))}
    assert timing.max_level_swing_speed > timing.max_swing_speed
    assert longest["level"] < longest["rising"]


def test_a_double_support_on_one_level_may_be_shorter_than_one_across_a_riser():
    """level_double_support: the transfer between two level swings on one level is shorter;
    every transfer next to a riser crossing keeps the thesis' t_DS."""
    timing = TimingParams(level_double_support=0.12)
    schedule = GaitSchedule(stairs_plan(step=0.10, riser=0.03), timing)
    swings = schedule.swings
    transfers = [round(b.t_lift - a.t_land, 9) for a, b in itertools.pairwise(swings)]
    # floor, floor | up, up | top, top: only after the first floor step and the first top
    # step do the stance and both swings stay on one level
    assert transfers == [0.12, 0.18, 0.18, 0.18, 0.12]
    shipped = GaitSchedule(stairs_plan(step=0.10, riser=0.03), TimingParams())
    assert [round(b.t_lift - a.t_land, 9)
            for a, b in itertools.pairwise(shipped.swings)] == [0.18] * 5
    with pytest.raises(Exception, match="level_double_support"):
        TimingParams(level_double_support=0.125).validate()


def test_a_smooth_slide_brings_the_zmp_box_to_rest_on_the_support_foot_before_lift_off():
    """zmp_slide = "smooth": over a double support the box eases out of one foot and into
    the other (zero speed at both ends, 1.5 x the mean speed halfway), where the thesis'
    linear slide is still moving at the last tick; single supports are unchanged."""
    plan = stairs_plan(step=0.10, riser=0.0)
    linear = GaitSchedule(plan, TimingParams())
    smooth = GaitSchedule(plan, TimingParams(zmp_slide="smooth"))
    a, b = linear.swings[0].t_land, linear.swings[1].t_lift  # a double support
    dt = 1e-4
    def speed(schedule, t):
        c = schedule.zmp_centres(np.array([t - dt, t + dt]))
        return float(np.linalg.norm(c[1, :2] - c[0, :2])) / (2 * dt)
    mean = float(np.linalg.norm(linear.zmp_centres(np.array([b]))[0, :2]
                                - linear.zmp_centres(np.array([a]))[0, :2])) / (b - a)
    assert speed(linear, b - 0.01) == pytest.approx(mean, rel=1e-3)
    assert speed(smooth, b - dt) < 0.01 * mean and speed(smooth, a + dt) < 0.01 * mean
    assert speed(smooth, 0.5 * (a + b)) == pytest.approx(1.5 * mean, rel=1e-3)
    ends = np.array([a, b])
    assert np.allclose(smooth.zmp_centres(ends), linear.zmp_centres(ends))
    single = np.linspace(linear.swings[1].t_lift, linear.swings[1].t_land, 7)
    assert np.allclose(smooth.zmp_centres(single), linear.zmp_centres(single))
