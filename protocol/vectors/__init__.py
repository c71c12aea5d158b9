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

from protocol.codec import encode
from protocol.messages import (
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
    }
    return {name: (message, {"seq": i, "stamp_ns": BASE_STAMP_NS + i, "sender": sender})
            for i, (name, (message, sender)) in enumerate(messages.items())}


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
    return {"compat_newer_minor_goal": (msgpack.packb(raw), "goal")}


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
    return out
