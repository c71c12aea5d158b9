"""Random and mutated bus messages for the daemons' subscribed keys and the goal queryable.

Each key gets payloads from one of these generators, drawn by a seeded RNG:

- random bytes (0-600 of them);
- the key's valid message, encoded, with bits flipped, bytes cut, inserted or
  deleted;
- the key's valid message unpacked, one value replaced (NaN, inf, a huge or
  negative number, a wrong type, a long string, a deep nesting, a missing or
  extra field, another protocol version) and packed again: msgpack that
  parses, then must be refused by the validation;
- a valid message of another type (the wrong type for the key);
- the valid message itself, now and then (the daemon must keep working).

:func:`expected_refusal` decodes a payload with the protocol's own codec, so
a test knows how many of the messages it sent the daemon must refuse at the
least (a daemon refuses more: an ack for no plan, a plan that is infeasible).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import Any

import msgpack
import numpy as np

from protocol import (
    Cancel,
    DepthFrame,
    ExecutionState,
    ExecutionStatus,
    FootPose,
    Footstep,
    FootstepPlan,
    GaitState,
    Goal,
    JointCommand,
    Keys,
    Message,
    PlanAck,
    ProtocolError,
    Side,
    Stance,
    Support,
    decode,
    encode,
)

from .harness import standing_robot_state


def seed_messages() -> dict[str, Message]:
    """One valid message of each type a daemon subscribes to (small depth frame)."""
    from robot_sim import model

    stance = Stance(left=FootPose(x=0.0, y=0.053, z=0.0, yaw=0.0),
                    right=FootPose(x=0.0, y=-0.053, z=0.0, yaw=0.0))
    swing = np.column_stack([np.linspace(0.0, 0.05, 5), np.full(5, 0.053),
                             np.array([0.0, 0.01, 0.02, 0.01, 0.0])])
    return {
        "DepthFrame": DepthFrame(width=8, height=6, fx=7.0, fy=7.0, cx=4.0, cy=3.0,
                                 depth=np.full((6, 8), 900, dtype=np.uint16),
                                 camera_position=np.array([0.0, 0.0, 0.5]),
                                 camera_orientation=np.array([0.0, 0.0, 0.0, 1.0]),
                                 capture_stamp_ns=1_000_000_000),
        "GaitState": GaitState(tick=3, support=Support.DOUBLE, com=np.array([0.0, 0.0, 0.22]),
                               zmp=np.zeros(3), left_foot=np.array([0.0, 0.053, 0.0, 0.0]),
                               right_foot=np.array([0.0, -0.053, 0.0, 0.0])),
        "ExecutionStatus": ExecutionStatus(plan_id="p", state=ExecutionState.IDLE),
        "PlanAck": PlanAck(plan_id="p", accepted=True),
        "Goal": Goal(goal_id="g", x=0.5, y=0.0),
        "RobotState": standing_robot_state(1),
        "FootstepPlan": FootstepPlan(plan_id="fuzz", start=stance, footsteps=[
            Footstep(side=Side.LEFT, x=0.05, y=0.053, z=0.0, yaw=0.0, swing_height=0.02,
                     swing=swing)]),
        "Cancel": Cancel(reason="fuzz"),
        "JointCommand": JointCommand(tick=1, joint_names=list(model.JOINT_NAMES),
                                     positions=model.STAND_POSTURE.copy()),
    }


@dataclass(frozen=True)
class Target:
    """One subscribed key (or the goal queryable) and the message type it carries."""

    daemon: str
    key: str
    message_type: str
    query: bool = False  # the goal queryable: payloads go out as queries
    also: tuple[str, ...] = ()  # other daemons subscribed to the same key (they count too)

    def counted_by(self, present: Iterable[str]) -> list[str]:
        """The daemons, of those ``present``, that decode and count what is sent here."""
        names = set(present)
        return [name for name in (self.daemon, *self.also) if name in names]


def targets(keys: Keys) -> list[Target]:
    """Every key a daemon of the stack subscribes to, and the goal queryable."""
    return [
        Target("planner", keys.depth, "DepthFrame"),
        Target("planner", keys.gait_state, "GaitState"),
        Target("planner", keys.execution_status, "ExecutionStatus"),
        Target("planner", keys.plan_ack, "PlanAck"),
        Target("planner", keys.goal, "Goal", query=True),
        # the planner places depth frames by the robot's head joints (camera_pose base_pose)
        Target("gait", keys.robot_state, "RobotState", also=("planner",)),
        Target("gait", keys.plan, "FootstepPlan"),
        Target("gait", keys.cancel, "Cancel"),
        Target("sim", keys.joint_command, "JointCommand"),
    ]


_NASTY: list[Any] = [math.nan, math.inf, -math.inf, 2**64, -(2**63) - 1, -1, 0, 1e308, "",
                     "x" * 5000, None, True, [], {}, [[[[[[[[[[[[[[[[1]]]]]]]]]]]]]]]],
                     b"\x00\xff", "\ud7ff\u2028", {"nested": {"deeper": [1, 2, 3]}}]


class Fuzzer:
    """Seeded payload generator for one set of valid messages."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self.valid = {name: encode(message, sender="fuzz")
                      for name, message in seed_messages().items()}
        self.trees = {name: msgpack.unpackb(data, raw=False)
                      for name, data in self.valid.items()}

    def payload(self, message_type: str) -> tuple[str, bytes]:
        """(generator name, payload) for a key carrying ``message_type``."""
        kind = self.rng.choice(["random", "bits", "cut", "splice", "tree", "tree", "tree",
                                "wrong_type", "valid"],
                               p=[0.12, 0.14, 0.08, 0.08, 0.16, 0.16, 0.16, 0.06, 0.04])
        data = self.valid[message_type]
        rng = self.rng
        if kind == "random":
            return kind, rng.bytes(int(rng.integers(0, 600)))
        if kind == "bits":
            out = bytearray(data)
            for _ in range(int(rng.integers(1, 9))):
                i = int(rng.integers(0, len(out)))
                out[i] ^= 1 << int(rng.integers(0, 8))
            return kind, bytes(out)
        if kind == "cut":
            return kind, data[: int(rng.integers(0, len(data)))]
        if kind == "splice":
            i = int(rng.integers(0, len(data)))
            j = min(len(data), i + int(rng.integers(0, 16)))
            return kind, data[:i] + rng.bytes(int(rng.integers(0, 16))) + data[j:]
        if kind == "wrong_type":
            other = [name for name in self.valid if name != message_type]
            return kind, self.valid[other[int(rng.integers(0, len(other)))]]
        if kind == "valid":
            return kind, data
        tree = _copy(self.trees[message_type])
        self._mutate_tree(tree)
        try:
            return kind, msgpack.packb(tree, use_bin_type=True)
        except (TypeError, ValueError, OverflowError):  # an int beyond msgpack's 64 bits
            return "random", rng.bytes(int(rng.integers(0, 600)))

    def _mutate_tree(self, tree: dict[str, Any]) -> None:
        rng = self.rng
        if rng.random() < 0.15:  # the envelope
            field = ["version", "type", "seq", "stamp_ns", "sender", "body"][
                int(rng.integers(0, 6))]
            if rng.random() < 0.3:
                tree.pop(field, None)
            elif field == "version":
                tree[field] = [int(rng.integers(0, 4)), int(rng.integers(0, 2**33))]
            else:
                tree[field] = _NASTY[int(rng.integers(0, len(_NASTY)))]
            return
        containers: list[Any] = []
        _collect(tree.get("body"), containers)
        if not containers:
            return
        parent = containers[int(rng.integers(0, len(containers)))]
        keys = list(parent.keys()) if isinstance(parent, dict) else list(range(len(parent)))
        if not keys:
            return
        key = keys[int(rng.integers(0, len(keys)))]
        action = rng.random()
        if isinstance(parent, dict) and action < 0.1:
            del parent[key]
        elif isinstance(parent, dict) and action < 0.2:
            parent["extra_field"] = 1
        elif isinstance(parent[key], (int, float)) and not isinstance(parent[key], bool) \
                and action < 0.5:
            parent[key] = parent[key] * float(rng.choice([-1.0, 1e6, 1e-9, 0.0, math.nan]))
        else:
            parent[key] = _NASTY[int(rng.integers(0, len(_NASTY)))]

    def stream(self, target_list: list[Target], count: int) -> Iterator[tuple[Target, str,
                                                                             bytes]]:
        """``count`` (target, generator, payload) triples over the targets, round robin."""
        for i in range(count):
            target = target_list[i % len(target_list)]
            kind, payload = self.payload(target.message_type)
            yield target, kind, payload


def expected_refusal(target: Target, payload: bytes) -> bool:
    """Whether the protocol itself refuses ``payload`` on ``target`` (undecodable or wrong type)."""
    try:
        message = decode(payload)
    except ProtocolError:
        return True
    return type(message).__name__ != target.message_type


def _copy(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _copy(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_copy(v) for v in value]
    return value


def _collect(value: Any, out: list[Any]) -> None:
    if isinstance(value, (dict, list)):
        out.append(value)
        for child in (value.values() if isinstance(value, dict) else value):
            _collect(child, out)
