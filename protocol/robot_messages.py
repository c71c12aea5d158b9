"""The robot and its daemons: sensor states, commands, pose estimate, status, heartbeats.

See ``protocol.message_base`` for what they share and SPEC.md for the wire form.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from protocol.errors import ProtocolError
from protocol.fields import (
    Array,
    Bool,
    Choice,
    Counters,
    Float,
    Int,
    Nullable,
    Str,
    wire,
)
from protocol.message_base import (
    F64,
    FSR4,
    ID,
    JOINT_NAMES,
    JOINT_VECTOR,
    MAX_COUNTERS,
    MAX_FOOTSTEPS,
    MAX_ID_LEN,
    POSE4,
    QUAT,
    TEXT,
    TICK,
    VEC3,
    ExecutionState,
    Message,
    Support,
    check_quaternion,
    check_same_length,
    register,
)


@register
@dataclass(kw_only=True, eq=False)
class ExecutionStatus(Message):
    """Progress of the gait on a plan, on every change and at 2 Hz or more.

    Attributes:
        plan_id: The plan being (or last) executed ("" when none).
        state: Gait state.
        step_index: Index of the footstep in progress, or of the last one
            completed once done; -1 before the first.
        steps_total: Number of footsteps in the plan.
        detail: Human-readable detail (e.g. why it failed).
    """

    plan_id: str = wire(ID, default="")
    state: ExecutionState = wire(Choice(ExecutionState))
    step_index: int = wire(Int(ge=-1, le=MAX_FOOTSTEPS), default=-1)
    steps_total: int = wire(Int(ge=0, le=MAX_FOOTSTEPS), default=0)
    detail: str = wire(TEXT, default="")


@register
@dataclass(kw_only=True, eq=False)
class GaitState(Message):
    """The gait's internal state each tick (for visualisation and logs).

    Attributes:
        tick: Gait tick counter.
        plan_id: Plan being executed ("" when none).
        step_index: Footstep in progress (-1 when none).
        support: Support phase.
        phase: Progress through the current phase, 0 to 1.
        com: Centre of mass position [3] [m].
        com_velocity: CoM velocity [3] [m/s].
        zmp: Zero-moment point [3] [m].
        left_foot: Left sole pose (x, y, z, yaw) [4] [m, rad].
        right_foot: Right sole pose (x, y, z, yaw) [4] [m, rad].
    """

    tick: int = wire(TICK)
    plan_id: str = wire(ID, default="")
    step_index: int = wire(Int(ge=-1, le=MAX_FOOTSTEPS), default=-1)
    support: Support = wire(Choice(Support))
    phase: float = wire(Float(ge=0.0, le=1.0), default=0.0)
    com: F64 = wire(VEC3)
    com_velocity: F64 = wire(VEC3, default_factory=lambda: np.zeros(3))
    zmp: F64 = wire(VEC3)
    left_foot: F64 = wire(POSE4)
    right_foot: F64 = wire(POSE4)


@register
@dataclass(kw_only=True, eq=False)
class RobotState(Message):
    """What the robot's drivers report each tick (100 Hz).

    Rules, checked in this order: ``joint_positions`` and ``joint_velocities``
    have one entry per name (the error names the vector that differs from
    ``joint_names``); ``joint_names`` are unique (names ``joint_names``);
    orientations are unit quaternions (names the orientation).

    Attributes:
        tick: Robot tick counter (the simulator's step in lockstep).
        joint_names: Actuated joints, URDF order.
        joint_positions: Measured joint angles [N] [rad].
        joint_velocities: Measured joint velocities [N] [rad/s].
        base_position: Estimated torso (base link) position [3] [m], world.
        base_orientation: Estimated torso orientation, quaternion (x, y, z, w) [4].
        imu_orientation: IMU orientation, quaternion (x, y, z, w) [4].
        imu_angular_velocity: Gyroscope [3] [rad/s], IMU frame.
        imu_linear_acceleration: Accelerometer [3] [m/s^2], IMU frame (includes gravity).
        left_fsr: Left sole FSR forces [4] [N]: front-left, front-right, rear-left, rear-right.
        right_fsr: Right sole FSR forces [4] [N], same order.
        left_contact: Left foot on the ground.
        right_contact: Right foot on the ground.
        fallen: The robot has fallen (torso tilt beyond the fall threshold).
    """

    tick: int = wire(TICK)
    joint_names: list[str] = wire(JOINT_NAMES)
    joint_positions: F64 = wire(JOINT_VECTOR)
    joint_velocities: F64 = wire(JOINT_VECTOR)
    base_position: F64 = wire(VEC3)
    base_orientation: F64 = wire(QUAT)
    imu_orientation: F64 = wire(QUAT)
    imu_angular_velocity: F64 = wire(VEC3)
    imu_linear_acceleration: F64 = wire(VEC3)
    left_fsr: F64 = wire(FSR4, default_factory=lambda: np.zeros(4))
    right_fsr: F64 = wire(FSR4, default_factory=lambda: np.zeros(4))
    left_contact: bool = wire(Bool(), default=False)
    right_contact: bool = wire(Bool(), default=False)
    fallen: bool = wire(Bool(), default=False)

    def validate(self, where: str) -> None:
        """Names and vectors have one length; names are unique; quaternions are unit."""
        check_same_length(where, joint_names=self.joint_names,
                           joint_positions=self.joint_positions,
                           joint_velocities=self.joint_velocities)
        if len(set(self.joint_names)) != len(self.joint_names):
            raise ProtocolError("duplicate joint names", field=f"{where}.joint_names")
        check_quaternion(self.base_orientation, f"{where}.base_orientation")
        check_quaternion(self.imu_orientation, f"{where}.imu_orientation")


@register
@dataclass(kw_only=True, eq=False)
class BasePose(Message):
    """The robot's own estimate of its base (torso) pose, with its covariance (100 Hz).

    Computed on board (the gait daemon's state estimator, ``runtime.estimation``)
    from what RobotState carries: joint encoders, IMU, FSR contacts; never from
    simulator ground truth. One per RobotState, for the same ``tick``.

    Rules, checked in this order: ``orientation`` is a unit quaternion (the error
    names it); ``covariance`` is symmetric within 1e-9 of its largest entry and
    its diagonal is not negative (names ``covariance``).

    Attributes:
        tick: The RobotState tick the estimate is for.
        position: Torso (base link) origin [3] [m], world.
        orientation: Torso orientation, quaternion (x, y, z, w) [4].
        linear_velocity: Velocity of the inertial unit [3] [m/s], world.
        covariance: Pose covariance [6, 6] over (x, y, z [m], rotation about
            world x, y, z [rad]) (ROS PoseWithCovariance order); the rotation
            error e is a world-frame rotation vector: R_true = Exp(e) R_estimated.
        left_contact: The left foot stands and anchors the estimate.
        right_contact: The right foot stands and anchors the estimate.
    """

    tick: int = wire(TICK)
    position: F64 = wire(VEC3)
    orientation: F64 = wire(QUAT)
    linear_velocity: F64 = wire(VEC3, default_factory=lambda: np.zeros(3))
    covariance: F64 = wire(Array("float64", (6, 6), max_size=36))
    left_contact: bool = wire(Bool(), default=False)
    right_contact: bool = wire(Bool(), default=False)

    def validate(self, where: str) -> None:
        """The orientation is a unit quaternion; the covariance is symmetric, diagonal >= 0."""
        check_quaternion(self.orientation, f"{where}.orientation")
        cov = np.asarray(self.covariance, dtype=np.float64)
        scale = max(1.0, float(np.max(np.abs(cov))))
        if float(np.max(np.abs(cov - cov.T))) > 1e-9 * scale:
            raise ProtocolError("must be symmetric", field=f"{where}.covariance")
        if bool((np.diag(cov) < 0.0).any()):
            raise ProtocolError("diagonal must not be negative", field=f"{where}.covariance")


@register
@dataclass(kw_only=True, eq=False)
class JointCommand(Message):
    """Joint position targets from the gait (100 Hz).

    Rules, checked in this order: ``positions`` (and ``velocities`` when present)
    have one entry per name (the error names the vector that differs from
    ``joint_names``); ``joint_names`` are unique (names ``joint_names``).

    A command may name any subset of the robot's joints: the named joints take
    the new targets, every other joint keeps its last commanded target (before
    the first command, the receiver's own: the simulator's stand posture, a
    real robot's measured position). A receiver ignores, and counts, a name
    it does not know (the rest of the command still applies). NAO's
    ``RHipYawPitch`` has no motor of its own: it follows ``LHipYawPitch``.

    Attributes:
        tick: Gait tick this command belongs to (the simulator steps once per
            command in lockstep).
        joint_names: Commanded joints (any subset, URDF order recommended).
        positions: Target angles [N] [rad].
        velocities: Optional feed-forward velocities [N] [rad/s].
    """

    tick: int = wire(TICK)
    joint_names: list[str] = wire(JOINT_NAMES)
    positions: F64 = wire(JOINT_VECTOR)
    velocities: F64 | None = wire(Nullable(JOINT_VECTOR), default=None)

    def validate(self, where: str) -> None:
        """Names and vectors have one length; names are unique."""
        check_same_length(where, joint_names=self.joint_names, positions=self.positions,
                           velocities=self.velocities)
        if len(set(self.joint_names)) != len(self.joint_names):
            raise ProtocolError("duplicate joint names", field=f"{where}.joint_names")


@register
@dataclass(kw_only=True, eq=False)
class Heartbeat(Message):
    """A daemon's periodic sign of life (1 Hz) on ``Keys.heartbeat(sender)``.

    Attributes:
        sender: Daemon id (also a key chunk: [A-Za-z0-9_.-]).
        state: Free-form state word ("starting", "ready", "planning", ...).
        uptime_s: Time since start [s].
        counters: Monotonic counters (ticks, overruns, messages, errors, ...).
    """

    sender: str = wire(Str(max_len=MAX_ID_LEN, non_empty=True, key_chunk=True))
    state: str = wire(ID, default="")
    uptime_s: float = wire(Float(ge=0.0), default=0.0)
    counters: dict[str, int] = wire(Counters(max_len=MAX_COUNTERS), default_factory=dict)


__all__ = ["BasePose", "ExecutionStatus", "GaitState", "Heartbeat", "JointCommand", "RobotState"]
