"""The simulator's fast paths change nothing the robot does or reports.

One batched motor call per physics step (with the velocity limits given once)
must move the robot exactly as one ``setJointMotorControl2`` per joint with
its ``maxVelocity`` did; ground truth asked for twice in one state is the
same reading.
"""

from __future__ import annotations

import numpy as np
import pybullet as pb

from protocol.scenario import parse_scenario
from robot_sim import model
from robot_sim.nao import NaoSim, SimParams
from robot_sim.sensors import SensorParams

EXACT = SimParams(sensors=SensorParams.exact())
PERIODS = 60  # 0.6 s: a squat and a sway, feet loaded and unloaded unevenly


def _scenario():
    return parse_scenario({
        "name": "t", "robot": {"start": [0.0, 0.0, 0.0]}, "goal": {"position": [1.0, 0.0]},
        "map": {"source": "ground-truth"},
        "patch": [{"center": [0.5, 0.0], "size": [0.2, 1.0], "height": 0.03}]})


def _motion(k: int) -> np.ndarray:
    """Joint targets of period ``k``: knees bend, hips roll, an arm swings fast."""
    q = model.STAND_POSTURE.copy()
    phase = 2.0 * np.pi * k / PERIODS
    for side in "LR":
        q[model.joint_index(f"{side}KneePitch")] += 0.3 * np.sin(phase) ** 2
        q[model.joint_index(f"{side}HipPitch")] -= 0.15 * np.sin(phase) ** 2
        q[model.joint_index(f"{side}AnklePitch")] -= 0.15 * np.sin(phase) ** 2
        q[model.joint_index(f"{side}HipRoll")] += 0.08 * np.sin(phase)
        q[model.joint_index(f"{side}AnkleRoll")] -= 0.08 * np.sin(phase)
    q[model.joint_index("LShoulderPitch")] = 1.4 + 1.2 * np.sign(np.sin(3 * phase))  # jumps
    q[model.joint_index("LHipYawPitch")] = -0.1 * np.sin(phase)
    return q


class PerJointNaoSim(NaoSim):
    """The simulator as it first commanded its motors: one call per joint and step,
    each naming the joint's velocity limit."""

    def _command(self, target: np.ndarray) -> None:
        self._targets = target
        p = self.params
        for i, jid in enumerate(self.joint_ids):
            pb.setJointMotorControl2(
                self.body, jid, pb.POSITION_CONTROL, targetPosition=float(target[i]),
                targetVelocity=0.0, force=float(model.JOINT_EFFORT_LIMIT[i] * p.effort_scale),
                maxVelocity=float(model.JOINT_VELOCITY_LIMIT[i]), positionGain=p.position_gain,
                velocityGain=p.velocity_gain, physicsClientId=self.client)


def _physical_state(sim: NaoSim) -> np.ndarray:
    joints = pb.getJointStates(sim.body, sim.joint_ids, physicsClientId=sim.client)
    base, orientation = pb.getBasePositionAndOrientation(sim.body, physicsClientId=sim.client)
    velocity, spin = pb.getBaseVelocity(sim.body, physicsClientId=sim.client)
    return np.array([v for s in joints for v in s[:2]] + [*base, *orientation, *velocity,
                                                           *spin])


def test_batched_motor_commands_move_the_robot_exactly_as_one_call_per_joint():
    with NaoSim(_scenario(), EXACT) as fast, PerJointNaoSim(_scenario(), EXACT) as reference:
        np.testing.assert_array_equal(_physical_state(fast), _physical_state(reference))
        for k in range(PERIODS):
            fast_state = fast.step_control(_motion(k))
            reference_state = reference.step_control(_motion(k))
            # bit for bit: the same physics, not merely close to it
            np.testing.assert_array_equal(_physical_state(fast), _physical_state(reference),
                                          err_msg=f"period {k}")
            np.testing.assert_array_equal(fast_state.fsr_left, reference_state.fsr_left)
        shoulder = model.joint_index("LShoulderPitch")
        speed = abs(pb.getJointState(fast.body, fast.joint_ids[shoulder],
                                     physicsClientId=fast.client)[1])
        assert speed <= model.JOINT_VELOCITY_LIMIT[shoulder] * 1.05  # still speed-limited


def test_ground_truth_is_one_reading_per_physics_state():
    with NaoSim(_scenario(), EXACT) as sim:
        first = sim.ground_truth()
        assert sim.ground_truth() is first  # the fall check, the referee, the camera share it
        sim.step_control(_motion(5))
        moved = sim.ground_truth()
        assert moved.t > first.t
        assert not np.array_equal(moved.com, first.com)
        torso = sim._link_pose(model.TORSO_LINK)
        np.testing.assert_array_equal(moved.torso.position, torso.position)
