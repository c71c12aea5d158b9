"""The sim daemon over loopback Zenoh: lockstep and live clocks, depth frames, falls."""

from __future__ import annotations

import json
import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh

from protocol import Heartbeat, JointCommand, Keys, RobotState
from protocol.scenario import load_scenario
from robot_sim import model
from robot_sim.estimator import head_camera_pose, quaternion_matrix
from runtime.bus import Bus
from runtime.launch import free_tcp_port

from .sim_harness import SCENARIOS, TIMEOUT, Harness

STAIRS = Path(sys.executable).parent / "stairs"


@pytest.fixture
def lockstep():
    # level inertial angles: the camera pose check below is the kinematics' (its error
    # from the inertial unit's roll and pitch is tests/robot_sim/test_estimator.py's)
    harness = Harness("stair-climbing-unknown.toml", 'clock="lockstep"',
                      'camera.resolution="qvga"', "camera.only_when_subscribed=false",
                      "physics.sensors.imu_angle_noise_deg=0.0")
    yield harness
    harness.close()


def test_lockstep_one_period_per_command_and_depth_frames(lockstep):
    first = lockstep.next_state()
    assert first.tick == 0 and first.joint_names == list(model.JOINT_NAMES)
    np.testing.assert_allclose(first.joint_positions, model.STAND_POSTURE, atol=0.01)
    assert first.left_contact and first.right_contact and not first.fallen
    ticks = []
    for _ in range(15):
        ticks.append(lockstep.command(model.STAND_POSTURE).tick)
    assert ticks == list(range(1, 16))  # exactly one control period per command
    # without commands the clock stands still (the state is only re-sent)
    time.sleep(0.6)
    assert lockstep.daemon.tick == 15
    while not lockstep.states.empty():
        assert lockstep.states.get().tick == 15
    # camera frames fall due on the simulated clock: 0.15 s at 30 Hz -> 5 frames
    frames = []
    deadline = time.monotonic() + TIMEOUT
    while len(frames) < 5 and time.monotonic() < deadline:
        try:
            frames.append(lockstep.frames.get(timeout=0.5))
        except queue.Empty:
            pass
    assert len(frames) == 5
    frame = frames[-1]
    assert frame.depth.shape == (240, 320) and frame.depth.dtype == np.uint16
    assert frame.fx == pytest.approx(570.3422 / 2)
    # the published camera pose is the robot's estimate: NAO's head at the start stance
    expected = head_camera_pose(load_scenario(SCENARIOS / "stair-climbing-unknown.toml"))
    np.testing.assert_allclose(frame.camera_position, expected.position, atol=3e-3)
    np.testing.assert_allclose(quaternion_matrix(frame.camera_orientation), expected.rotation,
                               atol=5e-3)
    assert (frame.depth > 0).mean() > 0.9  # the stairs and the floor are in range


def test_lockstep_is_deterministic():
    runs = []
    for _ in range(2):
        harness = Harness("flat-10-steps.toml", 'clock="lockstep"', "camera.enabled=false")
        try:
            harness.next_state()
            q = model.STAND_POSTURE.copy()
            for i in range(12):
                q[model.joint_index("HeadYaw")] = 0.1 * i
                q[model.joint_index("LShoulderPitch")] = 1.4 - 0.05 * i
                state = harness.command(q)
            runs.append(state)
        finally:
            harness.close()
    assert runs[0].tick == runs[1].tick == 12
    np.testing.assert_array_equal(runs[0].joint_positions, runs[1].joint_positions)
    np.testing.assert_array_equal(runs[0].imu_linear_acceleration,
                                  runs[1].imu_linear_acceleration)


def test_fall_is_published_and_stepping_stops(lockstep):
    lockstep.next_state()
    q = model.STAND_POSTURE.copy()
    for side in "LR":
        q[model.joint_index(f"{side}HipPitch")] = -1.5  # bow past 45 degrees
    state = None
    for _ in range(300):
        state = lockstep.command(q)
        if state.fallen:
            break
    assert state is not None and state.fallen
    tick = state.tick
    for _ in range(3):
        lockstep.commands.put(JointCommand(tick=999, joint_names=list(model.JOINT_NAMES),
                                           positions=model.STAND_POSTURE))
    time.sleep(0.5)
    assert lockstep.daemon.tick == tick  # no stepping after the fall
    assert lockstep.next_state().fallen  # and the fall keeps being published


def test_live_clock_runs_on_its_own_and_applies_commands():
    harness = Harness("flat-10-steps.toml", 'clock="live"', 'camera.resolution="qvga"')
    try:
        harness.next_state(lambda s: s.tick >= 30)  # advances without any command
        q = model.STAND_POSTURE.copy()
        head = model.joint_index("HeadYaw")
        q[head] = 0.5
        hip_l, hip_r = model.joint_index("LHipYawPitch"), model.joint_index("RHipYawPitch")
        q[hip_l] = -0.1
        harness.commands.put(JointCommand(tick=1, joint_names=list(model.JOINT_NAMES),
                                          positions=q))
        state = harness.next_state(lambda s: abs(s.joint_positions[head] - 0.5) < 0.01)
        assert state.joint_positions[hip_r] == pytest.approx(-0.1, abs=0.01)  # one motor
        # a command naming a subset moves only those joints
        harness.commands.put(JointCommand(tick=2, joint_names=["HeadYaw"],
                                          positions=np.array([-0.3])))
        state = harness.next_state(lambda s: abs(s.joint_positions[head] + 0.3) < 0.01)
        assert state.joint_positions[hip_l] == pytest.approx(-0.1, abs=0.01)
        assert not state.fallen
        # depth frames arrive while the physics keeps its own pace
        frame = harness.frames.get(timeout=TIMEOUT)
        assert frame.depth.shape == (240, 320) and (frame.depth > 0).any()
    finally:
        harness.close()


def _stairs(*args: str, **kwargs) -> subprocess.Popen:
    return subprocess.Popen([str(STAIRS), *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kwargs)


@pytest.mark.parametrize(("args", "needle"), [
    (["--scenario", "/no/such.toml"], "no such file"),
    (["--scenario", str(SCENARIOS / "flat-10-steps.toml"), "--set", "camera.rate_hz=-1"],
     "camera.rate_hz"),
    (["--scenario", str(SCENARIOS / "flat-10-steps.toml"), "--set", "physics.friction=0"],
     "physics.friction"),
    ([], "scenario: missing"),
])
def test_serve_bad_input_is_one_line_exit_2(args, needle):
    proc = _stairs("sim", "serve", *args)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 2
    lines = [line for line in err.splitlines() if not line.startswith("pybullet build time")]
    assert len(lines) == 1 and needle in lines[0]


def test_serve_process_publishes_and_stops_on_sigterm():
    port = free_tcp_port()
    proc = _stairs("sim", "serve", "--scenario", str(SCENARIOS / "simple-staircase-2cm.toml"),
                   "--clock", "live", "--set", f'bus.listen=["tcp/127.0.0.1:{port}"]',
                   "--set", "camera.enabled=false")
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
    session = zenoh.open(conf)
    try:
        states: queue.Queue[RobotState] = queue.Queue()
        bus = Bus(session, Keys("nao"), "test")
        bus.subscribe(Keys("nao").robot_state, RobotState, lambda _e, m: states.put(m))
        state = states.get(timeout=60)
        assert state.joint_names == list(model.JOINT_NAMES) and not state.fallen
        bus.close()
    finally:
        session.close()
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert "stopping: SIGTERM" in err


class Responder:
    """A controller stand-in: answers each RobotState with a JointCommand after ``delay``."""

    def __init__(self, harness: Harness, q: np.ndarray, delay: float) -> None:
        self.harness, self.q, self.delay = harness, q, delay
        self.answering = threading.Event()
        self.answering.set()
        self.stop = threading.Event()
        self.sent = 0
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while not self.stop.is_set():
            try:
                self.harness.states.get(timeout=0.1)
            except queue.Empty:
                continue
            while not self.harness.states.empty():  # the newest state only
                self.harness.states.get_nowait()
            if not self.answering.is_set():
                continue
            if self.delay:
                time.sleep(self.delay)
            self.sent += 1
            self.harness.commands.put(JointCommand(
                tick=self.sent, joint_names=list(model.JOINT_NAMES), positions=self.q))

    def close(self) -> None:
        self.stop.set()
        self.thread.join(2.0)


def _clock_window(harness: Harness, seconds: float) -> dict[str, float]:
    """Periods, late and missing ones and the real-time factor over ``seconds``."""
    pacer = harness.daemon.pacer.counters
    with harness.daemon._command_lock:  # the pacer counts under this lock
        t0, periods0, late0, missing0 = time.monotonic(), pacer.periods, pacer.late, \
            pacer.missing
    time.sleep(seconds)
    with harness.daemon._command_lock:
        wall = time.monotonic() - t0
        periods, late, missing = pacer.periods, pacer.late, pacer.missing
    return {"ticks": periods - periods0, "rtf": (periods - periods0) * 0.01 / wall,
            "late": late - late0, "missing": missing - missing0}


def test_live_clock_is_paced_lockstep(tmp_path):
    """Live clock: a prompt controller runs the robot at (never above) wall-clock pace; a
    slow one slows the robot's clock (late commands, none missing); a silent one leaves the
    robot on its held targets at the wall clock's pace, each period counted missing. The
    heartbeat and the referee's findings report it."""
    findings = tmp_path / "judge.json"
    harness = Harness("flat-10-steps.toml", 'clock="live"', "camera.enabled=false",
                      "live_command_wait_s=0.2", f"judge_out={json.dumps(str(findings))}")
    beats: queue.Queue = queue.Queue()
    harness.bus.subscribe(harness.keys.heartbeat("sim"), Heartbeat, lambda _e, m: beats.put(m))
    q = model.STAND_POSTURE.copy()
    head = model.joint_index("HeadYaw")
    q[head] = 0.3
    responder = Responder(harness, q, delay=0.0)
    try:
        harness.next_state(lambda s: s.tick >= 20)
        counted = harness.daemon.pacer.counters
        deadline = time.monotonic() + TIMEOUT
        while counted.on_time + counted.late < 100 and time.monotonic() < deadline:
            time.sleep(0.05)  # the bus routes settle: commands flow
        prompt = _clock_window(harness, 1.0)
        # a state lost on the bus stalls this reactive stand-in until the wait runs out
        assert prompt["missing"] <= 2
        assert 0.2 < prompt["rtf"] <= 1.03  # never faster than the wall clock (slower on a
        # loaded machine: the physics itself then takes longer than a period)
        responder.delay = 0.03  # 30 ms per answer: 3 periods' worth
        time.sleep(0.2)
        slow = _clock_window(harness, 1.0)
        assert slow["missing"] <= 2
        assert slow["late"] >= 0.8 * slow["ticks"] > 0
        assert slow["rtf"] < 0.4  # the robot waited for every command
        responder.answering.clear()
        time.sleep(0.3)
        silent = _clock_window(harness, 1.0)
        assert silent["missing"] == silent["ticks"]
        assert 1.5 * slow["rtf"] < silent["rtf"] <= 1.03  # no longer waits for commands
        state = harness.daemon.state
        assert state is not None and state.q[head] == pytest.approx(0.3, abs=0.01)  # held
        counters = harness.daemon.counters()
        assert counters["periods_missing"] >= silent["ticks"]
        assert counters["commands_late"] >= slow["late"]
        # the heartbeat reports the same figures (the first one sent after the silence)
        deadline = time.monotonic() + TIMEOUT
        while time.monotonic() < deadline:
            beat = beats.get(timeout=TIMEOUT)
            if beat.counters.get("periods_missing", 0) >= silent["missing"]:
                break
        assert beat.counters["commands_late"] >= slow["late"]
        assert 0 < beat.counters["real_time_factor_permille"] <= 1030
    finally:
        responder.close()
        harness.close()
    clock = json.loads(findings.read_text())["clock"]
    assert clock["periods_missing"] >= silent["missing"]
    assert clock["commands_late"] >= slow["late"]
    assert 0.0 < clock["real_time_factor"] <= 1.03
    assert clock["sim_time_s"] == pytest.approx(0.01 * clock["periods"])
