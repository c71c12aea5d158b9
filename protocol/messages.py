"""Message types of the stairs bus, protocol version 1 (see SPEC.md).

Each message is a keyword-only dataclass whose fields declare their wire kind
(``protocol.fields``). Units: metres, radians, seconds, newtons, unless a field
says otherwise; poses and positions are in the world frame (x forward, y left,
z up, floor z = 0); quaternions are (x, y, z, w), unit norm.

Arrays received from the wire are read-only views on the received bytes: copy
one (``arr.copy()``) before writing into it.

Equality (``==``) compares every field, arrays by value (NaN equal to NaN).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Any, ClassVar, TypeVar

import numpy as np
import numpy.typing as npt

from protocol.errors import ProtocolError
from protocol.fields import (
    UINT32_MAX,
    UINT64_MAX,
    Array,
    Bool,
    Choice,
    Counters,
    Float,
    Int,
    ListOf,
    Nullable,
    Str,
    Struct,
    schema_of,
    wire,
)
from protocol.mapfile import GridMap

F64 = npt.NDArray[np.float64]
F32 = npt.NDArray[np.float32]

# Size limits [elements unless stated] (SPEC.md, "Limits").
MAX_ID_LEN = 64  # [code points] plan ids, goal ids, sender ids
MAX_TEXT_LEN = 1024  # [code points] reasons, details
MAX_JOINTS = 64
MAX_FOOTSTEPS = 1024
MAX_SWING_SAMPLES = 1024
MAX_IMAGE_SIDE = 2048  # [px] depth frame width and height
MAX_MAP_CELLS = 4_194_304  # 2048 x 2048 cells, 16 MiB per float32 layer
MAX_TREE_VERTICES = 262_144
MAX_COUNTERS = 128
QUATERNION_NORM_TOLERANCE = 1e-3  # [-] allowed | |q| - 1 |

STAMP_NS = Int(ge=0, le=2**63 - 1)
TICK = Int(ge=0, le=UINT64_MAX)
ID = Str(max_len=MAX_ID_LEN)
TEXT = Str(max_len=MAX_TEXT_LEN)
VEC3 = Array("float64", (3,), max_size=3)
QUAT = Array("float64", (4,), max_size=4)
POSE4 = Array("float64", (4,), max_size=4)
FSR4 = Array("float64", (4,), max_size=4)
JOINT_VECTOR = Array("float64", ("N",), max_size=MAX_JOINTS)
JOINT_NAMES = ListOf(Str(max_len=MAX_ID_LEN, non_empty=True), max_len=MAX_JOINTS)
MAP_LAYER = Array("float32", ("ny", "nx"), max_size=MAX_MAP_CELLS, nan_ok=True)


class Side(enum.StrEnum):
    """Which foot."""

    LEFT = "left"
    RIGHT = "right"


class Support(enum.StrEnum):
    """Support phase of the gait (DESIGN 4.3 ``support``: 0 double, 1 left, 2 right)."""

    DOUBLE = "double"
    LEFT = "left"
    RIGHT = "right"


class ExecutionState(enum.StrEnum):
    """State of the gait daemon with respect to a footstep plan."""

    IDLE = "idle"  # no plan
    EXECUTING = "executing"  # walking the plan
    DONE = "done"  # every footstep executed, standing in double support
    STOPPED = "stopped"  # cancelled; standing
    FAILED = "failed"  # could not go on (e.g. infeasible MPC); see detail
    FALLEN = "fallen"  # the robot fell


def _values_equal(a: Any, b: Any) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        if a is None or b is None:
            return False
        x, y = np.asarray(a), np.asarray(b)
        if x.shape != y.shape:
            return False
        floats = x.dtype.kind == "f" and y.dtype.kind == "f"
        return bool(np.array_equal(x, y, equal_nan=floats))
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return len(a) == len(b) and all(_values_equal(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float) and a != a and b != b:
        return True
    return bool(a == b)


class Record:
    """Base of every schema dataclass: value equality and cross-field validation."""

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        return all(_values_equal(getattr(self, s.name), getattr(other, s.name))
                   for s in schema_of(type(self)))

    __hash__ = None  # type: ignore[assignment]

    def validate(self, where: str) -> None:
        """Check constraints between fields (raise ProtocolError); fields are valid already."""


class Message(Record):
    """Base of the top-level messages: each has a unique wire ``TYPE`` name."""

    TYPE: ClassVar[str]


MESSAGE_TYPES: dict[str, type[Message]] = {}

M = TypeVar("M", bound=type[Message])


def _message(cls: M) -> M:
    cls.TYPE = cls.__name__
    MESSAGE_TYPES[cls.TYPE] = cls
    schema_of(cls)
    return cls


def _check_quaternion(q: np.ndarray, where: str) -> None:
    x, y, z, w = np.asarray(q, dtype=np.float64).tolist()
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        raise ProtocolError(f"quaternion must have unit norm, got |q| = {norm:.6g}", field=where)


def _check_same_length(where: str, **arrays: Any) -> None:
    """Every present value as long as the first; the error names the first one that is not."""
    items = [(name, len(value)) for name, value in arrays.items() if value is not None]
    reference, length = items[0]
    for name, n in items[1:]:
        if n != length:
            raise ProtocolError(f"has {n} entries, {reference} has {length}",
                                field=f"{where}.{name}")


# --- nested structures -------------------------------------------------------------------


@dataclass(kw_only=True, eq=False)
class FootPose(Record):
    """Pose of a sole centre (centre of the sole box, on its bottom face).

    Attributes:
        x: Forward position [m].
        y: Left position [m].
        z: Height [m].
        yaw: Heading [rad]; roll and pitch are zero in a World of Stairs.
    """

    x: float = wire(Float())
    y: float = wire(Float())
    z: float = wire(Float())
    yaw: float = wire(Float())

    def as_array(self) -> F64:
        """(x, y, z, yaw) as a float64 array [4]."""
        return np.array([self.x, self.y, self.z, self.yaw])


@dataclass(kw_only=True, eq=False)
class Stance(Record):
    """Both feet in double support.

    Attributes:
        left: Left sole pose.
        right: Right sole pose.
    """

    left: FootPose = wire(Struct(FootPose))
    right: FootPose = wire(Struct(FootPose))


@dataclass(kw_only=True, eq=False)
class Footstep(Record):
    """One footstep: moves the named foot from its last pose to (x, y, z, yaw).

    Attributes:
        side: The foot that swings.
        x: Touch-down sole-centre x [m].
        y: Touch-down sole-centre y [m].
        z: Touch-down sole-centre z [m].
        yaw: Touch-down heading [rad].
        swing_height: Swing apex above the higher foothold [m] (thesis h).
        swing: Sole-centre positions [K, 3] (x, y, z) [m] from lift-off to
            touch-down, as checked by the planner (``runtime.swing.swing_path``);
            K = 0 when not sampled.
    """

    side: Side = wire(Choice(Side))
    x: float = wire(Float())
    y: float = wire(Float())
    z: float = wire(Float())
    yaw: float = wire(Float())
    swing_height: float = wire(Float(ge=0.0, le=1.0))
    swing: F64 = wire(Array("float64", ("K", 3), max_size=3 * MAX_SWING_SAMPLES),
                      default_factory=lambda: np.zeros((0, 3)))

    def pose(self) -> FootPose:
        """Touch-down pose."""
        return FootPose(x=self.x, y=self.y, z=self.z, yaw=self.yaw)


# --- messages ----------------------------------------------------------------------------


@_message
@dataclass(kw_only=True, eq=False)
class Goal(Message):
    """A walking goal: the payload of a query on ``Keys.goal``.

    Attributes:
        goal_id: Caller-chosen id, echoed in the reply.
        x: Goal centre x [m].
        y: Goal centre y [m].
        yaw: Wanted final heading [rad], or None for any.
        radius: Goal region radius [m] (thesis default 0.10).
    """

    goal_id: str = wire(ID, default="")
    x: float = wire(Float())
    y: float = wire(Float())
    yaw: float | None = wire(Nullable(Float()), default=None)
    radius: float = wire(Float(gt=0.0, le=100.0), default=0.10)


@_message
@dataclass(kw_only=True, eq=False)
class GoalReply(Message):
    """The planner's reply to a Goal query, sent once planning finished or was refused.

    Attributes:
        goal_id: The goal's id.
        accepted: True when a plan was found and published on ``Keys.plan``.
        reason: Why not ("" when accepted).
        plan_id: Id of the published plan ("" when refused).
        steps: Number of footsteps in the plan.
        tree_size: RRT vertices.
        iterations: RRT iterations.
        planning_time_ms: Planning wall time [ms].
    """

    goal_id: str = wire(ID, default="")
    accepted: bool = wire(Bool())
    reason: str = wire(TEXT, default="")
    plan_id: str = wire(ID, default="")
    steps: int = wire(Int(ge=0, le=MAX_FOOTSTEPS), default=0)
    tree_size: int = wire(Int(ge=0, le=UINT32_MAX), default=0)
    iterations: int = wire(Int(ge=0, le=UINT32_MAX), default=0)
    planning_time_ms: float = wire(Float(ge=0.0), default=0.0)


@_message
@dataclass(kw_only=True, eq=False)
class FootstepPlan(Message):
    """A footstep plan for the gait (thesis Ch. 3 output, Ch. 4 input).

    Rule: ``t_s`` equals ``t_ss + t_ds`` within 1e-6 s (the error names ``t_s``).
    Each footstep moves the
    named foot from its previous pose (the start stance for the first move of
    each foot); sides need not alternate.

    Attributes:
        plan_id: Unique id of this plan (non-empty).
        goal_id: The goal it answers ("" for a hand-written plan).
        start: Both sole poses at the start (double support).
        footsteps: Footsteps in execution order.
        t_s: Step duration T_s [s] (thesis 0.48).
        t_ss: Single-support duration [s] (thesis 0.30).
        t_ds: Double-support duration [s] (thesis 0.18); t_s = t_ss + t_ds.
        foot_length: Sole box length [m] (0.15).
        foot_width: Sole box width [m] (0.075).
    """

    plan_id: str = wire(Str(max_len=MAX_ID_LEN, non_empty=True))
    goal_id: str = wire(ID, default="")
    start: Stance = wire(Struct(Stance))
    footsteps: list[Footstep] = wire(ListOf(Struct(Footstep), max_len=MAX_FOOTSTEPS))
    t_s: float = wire(Float(gt=0.0, le=10.0), default=0.48)
    t_ss: float = wire(Float(gt=0.0, le=10.0), default=0.30)
    t_ds: float = wire(Float(ge=0.0, le=10.0), default=0.18)
    foot_length: float = wire(Float(gt=0.0, le=1.0), default=0.15)
    foot_width: float = wire(Float(gt=0.0, le=1.0), default=0.075)

    def validate(self, where: str) -> None:
        """T_s must equal t_ss + t_ds."""
        if abs(self.t_s - (self.t_ss + self.t_ds)) > 1e-6:
            raise ProtocolError(
                f"must equal t_ss + t_ds = {self.t_ss + self.t_ds:.6g}, got {self.t_s:.6g}",
                field=f"{where}.t_s")


@_message
@dataclass(kw_only=True, eq=False)
class PlanAck(Message):
    """The gait's answer to a FootstepPlan.

    Attributes:
        plan_id: The plan's id.
        accepted: True when the gait will execute it.
        reason: Why it was refused ("" when accepted).
    """

    plan_id: str = wire(ID)
    accepted: bool = wire(Bool())
    reason: str = wire(TEXT, default="")


@_message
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


@_message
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


@_message
@dataclass(kw_only=True, eq=False)
class DepthFrame(Message):
    """One depth image of the head camera (ASUS Xtion Pro: 640 x 480 at 30 Hz).

    The camera frame is the optical frame: x right, y down, z forward (RDF).
    A pixel (u, v) with depth d [m] is at ((u - cx) d / fx, (v - cy) d / fy, d)
    in it (u, v: column, row; pixel centres at integers).

    Rules: ``depth`` has shape [height, width] (the error names ``depth``);
    ``camera_orientation`` is a unit quaternion.

    Attributes:
        width: Image width [px], 1 to 2048.
        height: Image height [px], 1 to 2048.
        fx: Focal length along x [px].
        fy: Focal length along y [px].
        cx: Principal point x [px].
        cy: Principal point y [px].
        depth: Depth along the optical axis [mm], uint16 [height, width]; 0 = no return.
        camera_position: Optical frame origin in the world [3] [m], from the
            robot's state estimate (not ground truth).
        camera_orientation: Optical frame orientation in the world,
            quaternion (x, y, z, w) [4].
        capture_stamp_ns: Capture time [ns] on the robot's clock: ``RobotState.tick``
            x the control period (0.01 s), the clock of ``BasePose.tick``, so the
            frame pairs with the pose estimated at that tick.
    """

    width: int = wire(Int(ge=1, le=MAX_IMAGE_SIDE))
    height: int = wire(Int(ge=1, le=MAX_IMAGE_SIDE))
    fx: float = wire(Float(gt=0.0, le=1e5))
    fy: float = wire(Float(gt=0.0, le=1e5))
    cx: float = wire(Float(ge=-1e5, le=1e5))
    cy: float = wire(Float(ge=-1e5, le=1e5))
    depth: npt.NDArray[np.uint16] = wire(
        Array("uint16", ("height", "width"), max_size=MAX_IMAGE_SIDE * MAX_IMAGE_SIDE))
    camera_position: F64 = wire(VEC3)
    camera_orientation: F64 = wire(QUAT)
    capture_stamp_ns: int = wire(STAMP_NS)

    def validate(self, where: str) -> None:
        """The image has the declared shape; the orientation is a unit quaternion."""
        shape = np.shape(self.depth)
        if shape != (self.height, self.width):
            raise ProtocolError(f"shape {shape} differs from (height, width) = "
                                f"({self.height}, {self.width})", field=f"{where}.depth")
        _check_quaternion(self.camera_orientation, f"{where}.camera_orientation")

    def depth_m(self) -> F32:
        """Depth image in metres (float32, NaN where there is no return)."""
        metres = self.depth.astype(np.float32) * np.float32(1e-3)
        metres[self.depth == 0] = np.nan
        return metres


@_message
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
        _check_same_length(where, joint_names=self.joint_names,
                           joint_positions=self.joint_positions,
                           joint_velocities=self.joint_velocities)
        if len(set(self.joint_names)) != len(self.joint_names):
            raise ProtocolError("duplicate joint names", field=f"{where}.joint_names")
        _check_quaternion(self.base_orientation, f"{where}.base_orientation")
        _check_quaternion(self.imu_orientation, f"{where}.imu_orientation")


@_message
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
        _check_quaternion(self.orientation, f"{where}.orientation")
        cov = np.asarray(self.covariance, dtype=np.float64)
        scale = max(1.0, float(np.max(np.abs(cov))))
        if float(np.max(np.abs(cov - cov.T))) > 1e-9 * scale:
            raise ProtocolError("must be symmetric", field=f"{where}.covariance")
        if bool((np.diag(cov) < 0.0).any()):
            raise ProtocolError("diagonal must not be negative", field=f"{where}.covariance")


@_message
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
        _check_same_length(where, joint_names=self.joint_names, positions=self.positions,
                           velocities=self.velocities)
        if len(set(self.joint_names)) != len(self.joint_names):
            raise ProtocolError("duplicate joint names", field=f"{where}.joint_names")


@_message
@dataclass(kw_only=True, eq=False)
class ElevationMap(Message):
    """An elevation map: the same fields as the DESIGN 4.1 ``.npz`` file.

    Rules, checked in this order: ``elevation`` has at least one cell;
    ``variance``, ``min`` and ``max``, when present, have its shape (the error
    names the layer); ``variance`` is not negative. NaN marks an unknown cell;
    infinity is refused.

    Attributes:
        elevation: Heights [ny, nx] [m], float32, NaN = unknown.
        resolution: Cell edge [m].
        origin: World (x, y) [2] [m] of the outer corner of cell [0, 0]; cell
            [iy, ix] covers x in [ox + ix*res, ox + (ix+1)*res), same for y.
        variance: Optional height variance [ny, nx] [m^2].
        min: Optional lower height bound [ny, nx] [m].
        max: Optional upper height bound [ny, nx] [m].
        frame: Frame the map is expressed in.
    """

    elevation: F32 = wire(MAP_LAYER)
    resolution: float = wire(Float(gt=0.0, le=100.0))
    origin: F64 = wire(Array("float64", (2,), max_size=2))
    variance: F32 | None = wire(Nullable(MAP_LAYER), default=None)
    min: F32 | None = wire(Nullable(MAP_LAYER), default=None)
    max: F32 | None = wire(Nullable(MAP_LAYER), default=None)
    frame: str = wire(Str(max_len=MAX_ID_LEN), default="world")

    def validate(self, where: str) -> None:
        """The grid is non-empty and every layer has its shape; variance is not negative."""
        shape = np.shape(self.elevation)
        if shape[0] < 1 or shape[1] < 1:
            raise ProtocolError(f"must not be empty, got shape {shape}",
                                field=f"{where}.elevation")
        for name in ("variance", "min", "max"):
            layer = getattr(self, name)
            if layer is not None and np.shape(layer) != shape:
                raise ProtocolError(f"shape {np.shape(layer)} differs from elevation "
                                    f"{shape}", field=f"{where}.{name}")
        if self.variance is not None and bool((np.asarray(self.variance) < 0.0).any()):
            raise ProtocolError("must not be negative", field=f"{where}.variance")

    def to_grid(self, *, copy: bool = False) -> GridMap:
        """The map as a :class:`protocol.mapfile.GridMap`.

        Args:
            copy: Copy the layers (writable) instead of sharing them (a decoded
                message's arrays are read-only views).
        """
        def layer(values: np.ndarray | None) -> np.ndarray | None:
            return None if values is None or not copy else np.array(values, dtype=np.float32)

        elevation = np.array(self.elevation, dtype=np.float32) if copy else self.elevation
        return GridMap(elevation=elevation,
                       resolution=self.resolution,
                       origin=np.array(self.origin, dtype=np.float64) if copy else self.origin,
                       variance=layer(self.variance) if copy else self.variance,
                       min=layer(self.min) if copy else self.min,
                       max=layer(self.max) if copy else self.max, frame=self.frame)

    @classmethod
    def from_grid(cls, grid: GridMap) -> ElevationMap:
        """The message carrying ``grid`` (arrays shared where their dtype fits)."""
        def layer(value: np.ndarray | None) -> F32 | None:
            return None if value is None else np.asarray(value, dtype=np.float32)

        return cls(elevation=np.asarray(grid.elevation, dtype=np.float32),
                   resolution=float(grid.resolution),
                   origin=np.asarray(grid.origin, dtype=np.float64),
                   variance=layer(grid.variance), min=layer(grid.min), max=layer(grid.max),
                   frame=grid.frame)


@_message
@dataclass(kw_only=True, eq=False)
class PlannerTree(Message):
    """The RRT of a planning run, for visualisation.

    Vertex i is a double-support stance; ``parents[i]`` is its parent's index.

    Rules, checked in this order: ``left_feet``, ``right_feet`` and ``parents``
    have the N of ``midpoints`` (the error names the first that differs);
    ``parents[0] = -1`` (the root) and ``0 <= parents[i] < i`` otherwise (names
    ``parents``); ``path`` indices are in [0, N) (names ``path``).

    Attributes:
        plan_id: The plan this tree produced ("" if planning failed).
        goal_id: The goal it was grown for.
        midpoints: Feet midpoint and mean yaw (x, y, z, yaw) [N, 4] [m, rad].
        left_feet: Left sole pose (x, y, z, yaw) [N, 4].
        right_feet: Right sole pose (x, y, z, yaw) [N, 4].
        parents: Parent vertex index [N], int32.
        path: Vertex indices of the solution from the root [M], int32 (empty if none).
    """

    plan_id: str = wire(ID, default="")
    goal_id: str = wire(ID, default="")
    midpoints: F64 = wire(Array("float64", ("N", 4), max_size=4 * MAX_TREE_VERTICES))
    left_feet: F64 = wire(Array("float64", ("N", 4), max_size=4 * MAX_TREE_VERTICES))
    right_feet: F64 = wire(Array("float64", ("N", 4), max_size=4 * MAX_TREE_VERTICES))
    parents: npt.NDArray[np.int32] = wire(Array("int32", ("N",), max_size=MAX_TREE_VERTICES))
    path: npt.NDArray[np.int32] = wire(Array("int32", ("M",), max_size=MAX_TREE_VERTICES),
                                       default_factory=lambda: np.zeros(0, dtype=np.int32))

    def validate(self, where: str) -> None:
        """Arrays agree on N; parents form a tree rooted at vertex 0; path indices exist."""
        n = len(self.midpoints)
        parents = np.asarray(self.parents)
        path = np.asarray(self.path)
        _check_same_length(where, midpoints=self.midpoints, left_feet=self.left_feet,
                           right_feet=self.right_feet, parents=self.parents)
        if n:
            expected_max = np.arange(n) - 1
            if parents[0] != -1 or bool((parents[1:] < 0).any()) or \
                    bool((parents > expected_max).any()):
                raise ProtocolError("must be -1 for vertex 0 and in [0, i) for vertex i",
                                    field=f"{where}.parents")
        if path.size and (int(path.min()) < 0 or int(path.max()) >= n):
            raise ProtocolError(f"indices must be in [0, {n})", field=f"{where}.path")


@_message
@dataclass(kw_only=True, eq=False)
class Cancel(Message):
    """Stop walking: the gait finishes the current step and stands.

    Attributes:
        plan_id: Plan to cancel ("" = whatever is running).
        reason: Why (for logs).
    """

    plan_id: str = wire(ID, default="")
    reason: str = wire(TEXT, default="")


@_message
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


__all__ = [
    "MESSAGE_TYPES",
    "BasePose",
    "Cancel",
    "DepthFrame",
    "ElevationMap",
    "ExecutionState",
    "ExecutionStatus",
    "FootPose",
    "Footstep",
    "FootstepPlan",
    "GaitState",
    "Goal",
    "GoalReply",
    "Heartbeat",
    "JointCommand",
    "Message",
    "PlanAck",
    "PlannerTree",
    "RobotState",
    "Side",
    "Stance",
    "Support",
]
