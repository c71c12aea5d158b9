"""A box that moves (issue 11): scripts, the sliding, and the simulator moving it on command."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh

from protocol import DepthFrame, JointCommand, MoveBox
from protocol.errors import InputError
from protocol.scenario import load_scenario
from robot_sim import model
from robot_sim.box_motion import BoxMoveOrder, SceneMotion, moves_beside, parse_move_script
from runtime.launch import free_tcp_port
from runtime.mapping.config import SensorConfig
from runtime.mapping.projection import CameraIntrinsics, CameraPose, depth_to_points_numpy

from .sim_harness import TIMEOUT
from .sim_harness import Harness as SimHarness

SCENARIO = Path(__file__).resolve().parents[2] / "config" / "scenarios" / \
    "explore-moving-box.toml"
STAIRS = Path(sys.executable).parent / "stairs"


def test_a_script_reads_time_or_distance_target_heading_and_speed():
    by_time = parse_move_script("2.5s:0:1.0,-0.2")
    assert by_time.at_s == 2.5 and by_time.within_m is None
    assert by_time.order == BoxMoveOrder(patch=0, x=1.0, y=-0.2)
    near = parse_move_script(" 0.85m : 3 : 1, 0, 0.5 @ 0.3 ")
    assert near.within_m == 0.85 and near.at_s is None
    assert near.order == BoxMoveOrder(patch=3, x=1.0, y=0.0, yaw=0.5, speed_mps=0.3)


@pytest.mark.parametrize("text", ["", "2.5:0:1,0", "2.5s:0:1", "2.5s:-1:1,0", "2.5h:0:1,0",
                                  "2.5s:0:1,0@0", "2.5s:0:1,0@5", "-1s:0:1,0", "1s:x:1,0"])
def test_a_bad_script_is_refused_naming_the_option(text):
    with pytest.raises(InputError) as err:
        parse_move_script(text)
    assert err.value.field.startswith("move_box")


def test_a_box_slides_at_its_speed_and_stops_at_the_target():
    scene = SceneMotion(load_scenario(SCENARIO))
    scene.order(BoxMoveOrder(patch=0, x=1.0, y=0.0, yaw=math.pi / 2, speed_mps=0.3))
    positions = []
    while scene.moving:
        assert scene.step(0.01) == [0]
        positions.append((scene.poses[0].x, scene.poses[0].y, scene.poses[0].yaw))
    # 0.45 m at 0.3 m/s: 1.5 s of 10 ms periods, never faster than 3 mm a period
    assert len(positions) == 150
    steps = np.diff(np.array([(1.0, 0.45, 0.0), *positions]), axis=0)
    assert np.hypot(steps[:, 0], steps[:, 1]).max() <= 0.003 + 1e-12
    assert positions[-1] == pytest.approx((1.0, 0.0, math.pi / 2))
    assert scene.step(0.01) == []  # it stays
    moved = scene.scenario()
    assert moved.patches[0].center == (1.0, 0.0)
    assert float(moved.ground_height(1.0, 0.0)) == 0.25  # the terrain is where it stands
    assert float(moved.ground_height(1.0, 0.45)) == 0.0


def test_a_move_of_a_box_the_scenario_lacks_is_refused():
    scene = SceneMotion(load_scenario(SCENARIO))
    with pytest.raises(InputError, match="1 boxes"):
        scene.order(BoxMoveOrder(patch=1, x=0.0, y=0.0))
    assert not scene.moving


def test_the_scenarios_moves_are_read_from_beside_it(tmp_path):
    assert moves_beside(str(SCENARIO)) == ("1.0m:0:1.0,0.0@0.5",)
    scenario = tmp_path / "world.toml"
    assert moves_beside(str(scenario)) == ()  # none written: no moves
    (tmp_path / "world.moves").write_text("# a comment\n\n2s:0:1,0  # in 2 s\n3s:0:1,0,x\n")
    with pytest.raises(InputError) as err:
        moves_beside(str(scenario))
    assert err.value.field == "line 4" and err.value.source.endswith("world.moves")


def test_run_refuses_a_move_of_a_box_the_scenario_lacks_before_starting(tmp_path):
    result = subprocess.run([str(STAIRS), "sim", "run", "--scenario", str(SCENARIO), "--out",
                             str(tmp_path / "run"), "--move-box", "1m:3:0,0"],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert len(result.stderr.strip().splitlines()) == 1 and "1 boxes" in result.stderr
    assert not (tmp_path / "run").exists()  # nothing started, nothing written


def test_serve_refuses_a_bad_script_in_one_line_before_starting():
    result = subprocess.run([str(STAIRS), "sim", "serve", "--scenario", str(SCENARIO),
                             "--move-box", "1s:4:1.0,0.0"],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert len(result.stderr.strip().splitlines()) == 1
    assert "move_box" in result.stderr and "1 boxes" in result.stderr


def high_points_near(frame: DepthFrame, x: float, y: float, half: float = 0.2) -> int:
    """Points of the frame more than 5 cm above the floor within ``half`` [m] of (x, y).

    The box is 30 cm wide and 25 cm tall: the camera sees its front face.
    """
    k = CameraIntrinsics(frame.fx, frame.fy, frame.cx, frame.cy, frame.width, frame.height)
    pose = CameraPose.from_position_quaternion(frame.camera_position, frame.camera_orientation)
    points = depth_to_points_numpy(np.asarray(frame.depth), k, pose, SensorConfig())
    xyz = points.xyz
    near = (np.abs(xyz[:, 0] - x) < half) & (np.abs(xyz[:, 1] - y) < half)
    return int(np.count_nonzero(near & (xyz[:, 2] > 0.05)))


# a script that never fires within a test: in place of the scenario's own (explore-moving-
# box.moves: within 1.0 m of the box, which a box moved towards the robot comes)
NEVER = "9999s:0:1.0,0.45"


class Harness(SimHarness):
    """The sim daemon (lockstep, QVGA camera, box scripts) in a thread and a client session."""

    def __init__(self, *overrides: str, scripts: tuple[str, ...] = (NEVER,)) -> None:
        super().__init__(SCENARIO, 'clock="lockstep"', f"move_box={json.dumps(list(scripts))}",
                         'camera.resolution="qvga"', "camera.noise=false", *overrides)
        self.moves = self.bus.publisher(self.keys.move_box, MoveBox)

    def stand(self, periods: int) -> None:
        """Drive the lockstep clock ``periods`` control periods on the standing posture."""
        self.states.get(timeout=TIMEOUT)  # the simulator is up and heard
        for _ in range(periods):
            target = self.daemon.tick + 1
            deadline = time.monotonic() + TIMEOUT
            while self.daemon.tick < target:  # (re-sent: the first may precede the match)
                assert time.monotonic() < deadline, "the simulator did not step"
                self.sent += 1
                self.commands.put(JointCommand(tick=self.sent,
                                               joint_names=list(model.JOINT_NAMES),
                                               positions=model.STAND_POSTURE.copy()))
                wait = time.monotonic() + 0.5
                while self.daemon.tick < target and time.monotonic() < wait:
                    time.sleep(0.001)


def test_the_simulator_slides_a_box_on_a_bus_command_and_the_camera_sees_it_there():
    harness = Harness()
    try:
        harness.stand(20)
        before = harness.newest_frame()
        assert high_points_near(before, 1.0, 0.45) > 50  # the box, seen where it starts
        assert high_points_near(before, 1.0, 0.0) == 0
        # a box the scenario lacks is refused and counted; the daemon carries on
        harness.moves.put(MoveBox(patch=5, x=0.0, y=0.0))
        harness.moves.put(MoveBox(patch=0, x=1.0, y=0.0, speed_mps=0.5))
        harness.stand(120)  # 0.45 m at 0.5 m/s: 0.9 s
        pose = harness.daemon.scene.poses[0]
        assert (pose.x, pose.y) == pytest.approx((1.0, 0.0))
        harness.stand(10)
        after = harness.newest_frame()
        assert high_points_near(after, 1.0, 0.0) > 50  # seen where it is now
        assert high_points_near(after, 1.0, 0.45) == 0  # and no longer where it was
        counters = harness.daemon.counters()
        assert counters["move_box"] == 1 and counters["move_box_refused"] == 1
        assert harness.thread.is_alive()  # a refused message does not stop the daemon
    finally:
        harness.close()


def test_a_scripted_move_fires_at_its_robot_time():
    harness = Harness(scripts=("0.3s:0:1.0,0.2@1.0",))
    try:
        harness.stand(25)
        assert harness.daemon.scene.poses[0].y == pytest.approx(0.45)  # not yet: 0.25 s
        harness.stand(40)
        assert harness.daemon.scene.poses[0].y == pytest.approx(0.2)
        assert harness.daemon.counters()["move_box"] == 1
    finally:
        harness.close()


@pytest.mark.parametrize("name", ["secure-local", "secure-pc", "secure-robot"])
def test_on_a_secured_bus_only_the_client_identities_may_move_a_box(name):
    config = zenoh.Config.from_file(str(SCENARIO.parents[1] / "zenoh" / f"{name}.json5"))
    rules = json.loads(config.get_json("access_control"))
    allowed = {r["id"] for r in rules["rules"] if r["flows"] == ["ingress"]
               and "put" in r["messages"] and "stairs/*/v1/move_box" in r["key_exprs"]}
    assert allowed == {"client-scene"}
    subjects = {s for p in rules["policies"] if "client-scene" in p["rules"]
                for s in p["subjects"]}
    assert subjects == {"clients"}  # not the daemons, not anyone let in


def test_stairs_sim_move_box_moves_the_running_simulators_box():
    harness = Harness()
    try:
        harness.stand(5)
        endpoint = harness.daemon.config.bus.listen[0]
        bad = subprocess.run([str(STAIRS), "sim", "move-box", "0", "1.0", "0.0", "--speed",
                              "9", "--connect", endpoint], capture_output=True, text=True,
                             timeout=60)
        assert bad.returncode == 2 and "speed_mps" in bad.stderr  # nothing sent
        sent = subprocess.run([str(STAIRS), "sim", "move-box", "0", "1.0", "0.1", "--speed",
                               "1.0", "--connect", endpoint], capture_output=True, text=True,
                              timeout=60)
        assert sent.returncode == 0, sent.stderr
        deadline = time.monotonic() + TIMEOUT
        while harness.daemon.counters().get("move_box", 0) == 0:
            assert time.monotonic() < deadline, "the simulator never took the MoveBox"
            harness.stand(1)
        harness.stand(50)  # 0.35 m at 1 m/s
        assert (harness.daemon.scene.poses[0].x, harness.daemon.scene.poses[0].y) == \
            pytest.approx((1.0, 0.1))
    finally:
        harness.close()


def test_stairs_sim_move_box_says_when_no_simulator_listens():
    port = free_tcp_port()
    result = subprocess.run([str(STAIRS), "sim", "move-box", "0", "1.0", "0.0", "--wait", "1",
                             "--connect", f"tcp/127.0.0.1:{port}"], capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 1 and "no simulator" in result.stdout


def test_the_referee_counts_the_robots_contacts_with_a_box_slid_into_it(tmp_path):
    findings = tmp_path / "judge.json"
    harness = Harness(f"judge_out={json.dumps(str(findings))}")
    try:
        harness.stand(5)
        assert harness.daemon.judge is not None and harness.daemon.judge.box_contacts == {}
        # into the standing robot's shins (a box does not stop for anyone)
        harness.moves.put(MoveBox(patch=0, x=0.12, y=0.0, speed_mps=1.0))
        harness.stand(150)
        contacts = harness.daemon.judge.summary()["moved_box_contacts"]
        assert contacts and contacts[0]["patch"] == 0 and contacts[0]["periods"] > 0
        assert contacts[0]["links"]  # which of its links
    finally:
        harness.close()
    assert json.loads(findings.read_text())["moved_box_contacts"][0]["patch"] == 0
