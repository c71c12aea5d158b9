"""Golden vectors of protocol v1: bytes and the values they decode to (SPEC.md, "Vectors").

For each message type ``<name>.bin`` (the encoded bytes) and ``<name>.json``
(``protocol.jsonform.message_to_json`` of what they decode to). Files named
``compat_*`` decode to their JSON but do not re-encode to the same bytes (they
come from a newer minor version, with fields this version ignores). Files named
``refused_*`` must be refused: their JSON is ``{"error": ..., "field": ...}``.

Regenerate with ``python -m protocol.vectors`` (output is committed; the test
``tests/protocol/test_vectors.py`` checks it).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import msgpack
import numpy as np

from protocol.codec import MAX_NESTING, encode
from protocol.messages import (
    MAX_JOINTS,
    BasePose,
    Cancel,
    DepthFrame,
    ElevationMap,
    ExecutionState,
    ExecutionStatus,
    FootPose,
    Footstep,
    FootstepPlan,
    GaitState,
    Goal,
    GoalReply,
    Heartbeat,
    JointCommand,
    Message,
    MoveBox,
    PlanAck,
    PlannerTree,
    RobotState,
    Side,
    Stance,
    Support,
)

VECTOR_DIR = Path(__file__).resolve().parent
BASE_STAMP_NS = 1_765_530_000_000_000_000  # [ns] 2025-12-12, arbitrary fixed stamp

JOINTS = ["HeadYaw", "HeadPitch", "LHipYawPitch", "LHipRoll", "LHipPitch", "LKneePitch"]


def snake_case(name: str) -> str:
    """``FootstepPlan`` -> ``footstep_plan``."""
    return re.sub(r"(?<!^)(?=[A-Z])", "_", name).lower()


def _plan() -> FootstepPlan:
    steps = []
    for i, (side, x, y, z) in enumerate([(Side.RIGHT, 0.06, -0.055, 0.0),
                                         (Side.LEFT, 0.14, 0.055, 0.02),
                                         (Side.RIGHT, 0.14, -0.055, 0.02)]):
        swing = np.array([[x - 0.06 * (i > 0), y, 0.0], [x - 0.03, y, 0.04], [x, y, z]])
        steps.append(Footstep(side=side, x=x, y=y, z=z, yaw=0.0625 * i, swing_height=0.02,
                              swing=swing))
    return FootstepPlan(plan_id="plan-1", goal_id="goal-1",
                        start=Stance(left=FootPose(x=0.0, y=0.055, z=0.0, yaw=0.0),
                                     right=FootPose(x=0.0, y=-0.055, z=0.0, yaw=0.0)),
                        footsteps=steps)


def examples() -> dict[str, tuple[Message, dict[str, Any]]]:
    """One valid example of each message type (and variants), with envelope arguments."""
    depth = np.arange(12, dtype=np.uint16).reshape(3, 4) * 250
    depth[0, 0] = 0  # no return
    elevation = np.array([[0.0, 0.0, np.nan], [0.02, 0.02, 0.04]], dtype=np.float32)
    messages: dict[str, tuple[Message, str]] = {
        "goal": (Goal(goal_id="goal-1", x=1.0, y=0.0, yaw=None, radius=0.1), "client"),
        "goal_reply": (GoalReply(goal_id="goal-1", accepted=True, plan_id="plan-1", steps=3,
                                 tree_size=454, iterations=600, planning_time_ms=331.5),
                       "planner"),
        "footstep_plan": (_plan(), "planner"),
        "plan_ack": (PlanAck(plan_id="plan-1", accepted=False,
                             reason="footstep 2: rise 0.06 m exceeds 0.045 m"), "gait"),
        "execution_status": (ExecutionStatus(plan_id="plan-1", state=ExecutionState.EXECUTING,
                                             step_index=1, steps_total=3), "gait"),
        "gait_state": (GaitState(tick=4321, plan_id="plan-1", step_index=1,
                                 support=Support.LEFT, phase=0.25,
                                 com=np.array([0.1, 0.01, 0.26]),
                                 com_velocity=np.array([0.12, -0.02, 0.0]),
                                 zmp=np.array([0.08, 0.05, 0.0]),
                                 left_foot=np.array([0.06, 0.055, 0.0, 0.0]),
                                 right_foot=np.array([0.0, -0.055, 0.01, 0.0])), "gait"),
        "depth_frame": (DepthFrame(width=4, height=3, fx=3.5, fy=3.5, cx=1.5, cy=1.0,
                                   depth=depth, camera_position=np.array([0.05, 0.0, 0.52]),
                                   camera_orientation=np.array([-0.5, 0.5, -0.5, 0.5]),
                                   capture_stamp_ns=BASE_STAMP_NS - 5_000_000), "sim"),
        "robot_state": (RobotState(tick=4320, joint_names=JOINTS,
                                   joint_positions=np.linspace(-0.5, 0.5, len(JOINTS)),
                                   joint_velocities=np.zeros(len(JOINTS)),
                                   base_position=np.array([0.0, 0.0, 0.33]),
                                   base_orientation=np.array([0.0, 0.0, 0.0, 1.0]),
                                   imu_orientation=np.array([0.0, 0.0, 0.0, 1.0]),
                                   imu_angular_velocity=np.array([0.001, -0.002, 0.0]),
                                   imu_linear_acceleration=np.array([0.0, 0.0, 9.81]),
                                   left_fsr=np.array([6.5, 6.5, 6.0, 6.0]),
                                   right_fsr=np.array([7.0, 7.0, 6.5, 6.5]),
                                   left_contact=True, right_contact=True, fallen=False),
                        "sim"),
        "joint_command": (JointCommand(tick=4321, joint_names=JOINTS,
                                       positions=np.linspace(-0.25, 0.25, len(JOINTS))),
                          "gait"),
        "joint_command_with_velocities": (
            JointCommand(tick=4322, joint_names=JOINTS[:2], positions=np.array([0.0, 0.1]),
                         velocities=np.array([0.0, -0.5])), "gait"),
        "elevation_map": (ElevationMap(elevation=elevation, resolution=0.01,
                                       origin=np.array([-0.5, -1.0])), "planner"),
        "elevation_map_layers": (ElevationMap(
            elevation=elevation, resolution=0.02, origin=np.array([0.25, -0.25]),
            variance=np.full(elevation.shape, 1e-4, dtype=np.float32),
            min=elevation - np.float32(0.01), max=elevation + np.float32(0.01), frame="map"),
            "planner"),
        "planner_tree": (PlannerTree(
            plan_id="plan-1", goal_id="goal-1",
            midpoints=np.array([[0.0, 0.0, 0.0, 0.0], [0.03, 0.0, 0.0, 0.0],
                                [0.07, 0.0, 0.01, 0.0]]),
            left_feet=np.array([[0.0, 0.055, 0.0, 0.0], [0.0, 0.055, 0.0, 0.0],
                                [0.14, 0.055, 0.02, 0.0]]),
            right_feet=np.array([[0.0, -0.055, 0.0, 0.0], [0.06, -0.055, 0.0, 0.0],
                                 [0.0, -0.055, 0.0, 0.0]]),
            parents=np.array([-1, 0, 1], dtype=np.int32),
            path=np.array([0, 1, 2], dtype=np.int32)), "planner"),
        "cancel": (Cancel(plan_id="plan-1", reason="user"), "client"),
        "heartbeat": (Heartbeat(sender="gait", state="ready", uptime_s=12.5,
                                counters={"ticks": 1250, "overruns": 0}), "gait"),
        # at a limit: 64 code points of two-byte characters (128 bytes) is a valid id
        "limit_goal_id_64_code_points": (Goal(goal_id="\u00e9" * 64, x=0.5, y=0.25),
                                         "client"),
        # added after the others: their seq and stamp stay as committed
        "base_pose": (BasePose(tick=4320, position=np.array([0.52, -0.01, 0.335]),
                               orientation=np.array([0.0, 0.0, 0.0087265, 0.9999619]),
                               linear_velocity=np.array([0.15, 0.0, 0.0]),
                               covariance=_pose_covariance(), left_contact=True,
                               right_contact=False), "gait"),
        "move_box": (MoveBox(patch=1, x=1.1, y=0.3, yaw=0.25, speed_mps=0.2), "operator"),
    }
    return {name: (message, {"seq": i, "stamp_ns": BASE_STAMP_NS + i, "sender": sender})
            for i, (name, (message, sender)) in enumerate(messages.items())}


def _pose_covariance() -> np.ndarray:
    """A 6x6 pose covariance: 2 mm, 1 mm, 3 mm; 0.05, 0.05, 0.3 deg; x-yaw correlated."""
    sigma = np.array([2e-3, 1e-3, 3e-3, 8.7e-4, 8.7e-4, 5.2e-3])
    correlation = np.eye(6)
    correlation[0, 5] = correlation[5, 0] = 0.5
    return np.outer(sigma, sigma) * correlation


def _raw(name: str) -> dict[str, Any]:
    message, envelope = examples()[name]
    raw: dict[str, Any] = msgpack.unpackb(encode(message, **envelope))
    return raw


def compat_examples() -> dict[str, tuple[bytes, str]]:
    """Messages of a newer minor version: bytes, and the example they must decode like."""
    raw = _raw("goal")
    raw["version"] = [1, 7]
    raw["trace"] = "abc"  # unknown envelope key
    raw["body"]["priority"] = 3  # unknown body field
    raw["body"]["hint"] = {"via": [0.5, 0.0]}
    out = {"compat_newer_minor_goal": (msgpack.packb(raw), "goal")}
    raw = _raw("goal")
    raw["version"] = [1, 1]  # a newer minor's unknown field, nested to the limit
    raw["body"]["deep"] = _nested(MAX_NESTING - 2)  # envelope 1, body 2, 30 more: level 32
    out["compat_limit_nesting_32_levels"] = (msgpack.packb(raw), "goal")
    return out


def _nested(levels: int) -> Any:
    """``levels`` arrays, one inside the other, around a 0."""
    value: Any = 0
    for _ in range(levels):
        value = [value]
    return value


def _pack_map(pairs: list[tuple[Any, bytes]]) -> bytes:
    """A msgpack map from (key, already packed value) pairs, duplicates kept as given."""
    packer = msgpack.Packer(use_bin_type=True)
    return packer.pack_map_header(len(pairs)) + b"".join(
        packer.pack(key) + value for key, value in pairs)


def _with_body(raw: dict[str, Any], body: bytes) -> bytes:
    """The envelope of ``raw`` with its body replaced by the packed ``body``."""
    return _pack_map([(key, body if key == "body" else msgpack.packb(value))
                      for key, value in raw.items()])


def refused_examples() -> dict[str, tuple[bytes, str, str]]:
    """Messages every decoder must refuse: bytes, error type, field named."""
    out: dict[str, tuple[bytes, str, str]] = {}

    raw = _raw("goal")
    raw["version"] = [2, 0]
    out["refused_major_version"] = (msgpack.packb(raw), "VersionError", "version")

    raw = _raw("footstep_plan")
    raw["body"]["footsteps"][0]["x"] = float("nan")
    out["refused_nan_in_plan"] = (msgpack.packb(raw), "ProtocolError",
                                  "FootstepPlan.footsteps[0].x")

    raw = _raw("depth_frame")
    raw["body"]["height"] = 4
    out["refused_depth_shape"] = (msgpack.packb(raw), "ProtocolError", "DepthFrame.depth")

    raw = _raw("depth_frame")
    raw["body"]["depth"][2] = raw["body"]["depth"][2][:-2]
    out["refused_depth_short_data"] = (msgpack.packb(raw), "ProtocolError", "DepthFrame.depth")

    raw = _raw("depth_frame")
    raw["body"]["depth"][0] = "float32"
    out["refused_depth_dtype"] = (msgpack.packb(raw), "ProtocolError", "DepthFrame.depth")

    raw = _raw("execution_status")
    raw["body"]["state"] = "running"
    out["refused_unknown_state"] = (msgpack.packb(raw), "ProtocolError",
                                    "ExecutionStatus.state")

    raw = _raw("cancel")
    raw["type"] = "Teleport"
    out["refused_unknown_type"] = (msgpack.packb(raw), "ProtocolError", "type")

    raw = _raw("joint_command")
    del raw["body"]["positions"]
    out["refused_missing_field"] = (msgpack.packb(raw), "ProtocolError",
                                    "JointCommand.positions")

    raw = _raw("cancel")
    del raw["stamp_ns"]
    out["refused_missing_envelope_field"] = (msgpack.packb(raw), "ProtocolError", "stamp_ns")

    # cross-field rules: the error names the dependent field (SPEC 4)
    raw = _raw("footstep_plan")
    raw["body"]["t_s"] = 0.5
    out["refused_rule_t_s"] = (msgpack.packb(raw), "ProtocolError", "FootstepPlan.t_s")

    raw = _raw("joint_command")
    raw["body"]["positions"] = _array_raw(np.zeros(len(JOINTS) - 1))
    out["refused_rule_positions_length"] = (msgpack.packb(raw), "ProtocolError",
                                            "JointCommand.positions")

    raw = _raw("joint_command_with_velocities")
    raw["body"]["velocities"] = _array_raw(np.zeros(3))
    out["refused_rule_velocities_length"] = (msgpack.packb(raw), "ProtocolError",
                                             "JointCommand.velocities")

    raw = _raw("robot_state")
    raw["body"]["joint_names"][1] = raw["body"]["joint_names"][0]
    out["refused_rule_duplicate_joint_names"] = (msgpack.packb(raw), "ProtocolError",
                                                 "RobotState.joint_names")

    raw = _raw("depth_frame")
    raw["body"]["camera_orientation"] = _array_raw(np.array([0.0, 0.0, 0.0, 2.0]))
    out["refused_rule_quaternion_norm"] = (msgpack.packb(raw), "ProtocolError",
                                           "DepthFrame.camera_orientation")

    raw = _raw("planner_tree")
    raw["body"]["parents"] = _array_raw(np.array([-1, 0, 2], dtype=np.int32))
    out["refused_rule_tree_parents"] = (msgpack.packb(raw), "ProtocolError",
                                        "PlannerTree.parents")

    cov = _pose_covariance()
    cov[0, 5] += 1e-6  # no longer symmetric
    raw = _raw("base_pose")
    raw["body"]["covariance"] = _array_raw(cov)
    out["refused_rule_covariance_symmetric"] = (msgpack.packb(raw), "ProtocolError",
                                                "BasePose.covariance")

    raw = _raw("elevation_map_layers")
    raw["body"]["variance"] = _array_raw(np.zeros((3, 3), dtype=np.float32))
    out["refused_rule_layer_shape"] = (msgpack.packb(raw), "ProtocolError",
                                       "ElevationMap.variance")

    # limits
    raw = _raw("goal_reply")
    raw["body"]["tree_size"] = 2**32  # uint32 ends at 2^32 - 1
    out["refused_limit_uint32"] = (msgpack.packb(raw), "ProtocolError", "GoalReply.tree_size")

    raw = _raw("goal")
    raw["version"] = [1, 2**32]
    out["refused_limit_minor_uint32"] = (msgpack.packb(raw), "ProtocolError", "version")

    raw = _raw("goal")
    raw["seq"] = -1
    out["refused_limit_seq_negative"] = (msgpack.packb(raw), "ProtocolError", "seq")

    raw = _raw("goal")
    raw["body"]["goal_id"] = "\u00e9" * 65
    out["refused_limit_id_65_code_points"] = (msgpack.packb(raw), "ProtocolError",
                                              "Goal.goal_id")

    raw = _raw("joint_command")
    names = [f"J{i}" for i in range(MAX_JOINTS + 1)]
    raw["body"]["joint_names"] = names
    raw["body"]["positions"] = _array_raw(np.zeros(len(names)))
    out["refused_limit_joints"] = (msgpack.packb(raw), "ProtocolError",
                                   "JointCommand.joint_names")

    raw = _raw("goal")
    raw["body"]["deep"] = _nested(MAX_NESTING - 1)  # level 33
    out["refused_limit_nesting_33_levels"] = (msgpack.packb(raw), "ProtocolError", "payload")

    # malformed payloads
    message, envelope = examples()["goal"]
    goal = encode(message, **envelope)
    out["refused_malformed_empty"] = (b"", "ProtocolError", "payload")
    out["refused_malformed_truncated"] = (goal[:-3], "ProtocolError", "payload")
    out["refused_malformed_trailing_bytes"] = (goal + b"\xc0", "ProtocolError", "payload")
    sender = msgpack.packb("client")
    assert goal.count(sender) == 1
    out["refused_malformed_bad_utf8"] = (goal.replace(sender, sender[:-1] + b"\xff"),
                                         "ProtocolError", "payload")
    raw = _raw("goal")
    pairs = [(key, msgpack.packb(value)) for key, value in raw["body"].items()]
    out["refused_malformed_duplicate_key"] = (
        _with_body(raw, _pack_map([*pairs, ("x", msgpack.packb(5.0))])), "ProtocolError",
        "payload")
    out["refused_malformed_bin_key"] = (
        _with_body(raw, _pack_map([*pairs, (b"x", msgpack.packb(5.0))])), "ProtocolError",
        "payload")
    out["refused_malformed_ext"] = (
        _with_body(raw, _pack_map([*pairs, ("when", msgpack.packb(msgpack.ExtType(1, b"t")))])),
        "ProtocolError", "payload")
    out["refused_malformed_not_a_map"] = (msgpack.packb([1, 0]), "ProtocolError", "envelope")
    return out


def _array_raw(array: np.ndarray) -> list[Any]:
    """A numeric array in its wire form (SPEC 3.2), without the message's checks."""
    little = array.astype(array.dtype.newbyteorder("<"))
    return [str(array.dtype), list(array.shape), little.tobytes()]
