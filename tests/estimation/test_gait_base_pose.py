"""The gait daemon publishes its base pose estimate on base_pose, one per robot state.

The daemon runs in-process on loopback Zenoh; the test plays the robot: a NAO
standing in its stand posture at 100 Hz whose gyro is 1 deg/s off about z (its
inertial unit's yaw drifts with it, as NAO's does).
"""

from __future__ import annotations

import math
import threading
import time
from typing import Any

import numpy as np

from protocol import Keys, RobotState
from protocol.messages import BasePose
from robot_sim import model
from runtime.bus import Bus
from runtime.config import load_config
from runtime.daemons.gait import GaitDaemon, GaitDaemonConfig
from runtime.service import BusConfig, open_session
from tests.reliability.harness import free_port, wait_until

GYRO_BIAS_Z = math.radians(1.0)  # [rad/s]


def standing_state(tick: int) -> RobotState:
    """The robot standing still at tick ``tick`` (10 ms each) with a drifting inertial yaw."""
    yaw = GYRO_BIAS_Z * tick * 0.01
    n = len(model.JOINT_NAMES)
    return RobotState(tick=tick, joint_names=list(model.JOINT_NAMES),
                      joint_positions=model.STAND_POSTURE.copy(), joint_velocities=np.zeros(n),
                      base_position=np.zeros(3), base_orientation=np.array([0.0, 0, 0, 1.0]),
                      imu_orientation=np.array([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]),
                      imu_angular_velocity=np.array([0.0, 0.0, GYRO_BIAS_Z]),
                      imu_linear_acceleration=np.array([0.0, 0.0, 9.81]),
                      left_fsr=np.full(4, 6.6), right_fsr=np.full(4, 6.6),
                      left_contact=True, right_contact=True)


def test_the_gait_publishes_the_base_pose_for_every_robot_state():
    config = load_config(GaitDaemonConfig, "config/gait.toml", [
        f'bus.listen=["tcp/127.0.0.1:{free_port()}"]', 'bus.zenoh_config=""',
        "start=[0.5, -0.2, 0.0, 0.3]"])
    daemon = GaitDaemon(config)
    thread = threading.Thread(target=daemon.run, daemon=True)
    thread.start()
    session = open_session(BusConfig(connect=tuple(config.bus.listen)))
    received: list[BasePose] = []
    lock = threading.Lock()

    def on_pose(_envelope: Any, pose: BasePose) -> None:
        with lock:
            received.append(pose)

    try:
        wait_until(lambda: daemon.state_word == "ready", 60, "gait ready")
        keys = Keys("nao")
        bus = Bus(session, keys, "test")
        bus.subscribe(keys.base_pose, BasePose, on_pose)
        states = bus.publisher(keys.robot_state, RobotState)
        time.sleep(0.3)  # the subscription reaches the daemon
        sent = 300  # 3 s of the robot's 100 Hz sensor cycle
        for tick in range(1, sent + 1):
            states.put(standing_state(tick))
            wait_until(lambda t=tick: daemon.stats["ticks"] >= t - 20, 10, "the gait's ticks")
            time.sleep(0.01)
        wait_until(lambda: len(received) >= sent - daemon.stats["skipped_states"] - 5, 10,
                   "a base pose per robot state")
    finally:
        daemon.request_stop("test over")
        thread.join(10.0)
        session.close()
    assert not thread.is_alive()
    with lock:
        poses = list(received)
    ticks = [p.tick for p in poses]
    assert ticks == sorted(set(ticks))  # one per state, in order
    last = poses[-1]
    assert last.tick == sent
    # standing where config.start puts it, facing 0.3 rad: the gyro's 3 deg of drift is not
    # taken for a turn
    yaw = 2.0 * math.atan2(last.orientation[2], last.orientation[3])
    assert abs(math.degrees(yaw - 0.3)) < 0.1
    assert np.linalg.norm(last.position[:2] - np.array([0.5, -0.2])) < 0.03
    assert 0.25 < last.position[2] < 0.40  # the torso above the soles
    assert last.left_contact and last.right_contact
    assert np.linalg.eigvalsh(last.covariance).min() > 0.0
    assert math.sqrt(last.covariance[5, 5]) < math.radians(1.0)
