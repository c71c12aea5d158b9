"""Footstep plans and goals: what the planner is asked and answers, what the gait is sent.

See ``protocol.message_base`` for what they share and SPEC.md for the wire form.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from protocol.errors import ProtocolError
from protocol.fields import (
    UINT32_MAX,
    Array,
    Bool,
    Choice,
    Float,
    Int,
    ListOf,
    Nullable,
    Str,
    Struct,
    wire,
)
from protocol.message_base import (
    F64,
    ID,
    MAX_FOOTSTEPS,
    MAX_ID_LEN,
    MAX_SWING_SAMPLES,
    MAX_TREE_VERTICES,
    TEXT,
    Message,
    Record,
    Side,
    check_same_length,
    register,
)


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


@register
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


@register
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


@register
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


@register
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


@register
@dataclass(kw_only=True, eq=False)
class Cancel(Message):
    """Stop walking: the gait finishes the current step and stands.

    Attributes:
        plan_id: Plan to cancel ("" = whatever is running).
        reason: Why (for logs).
    """

    plan_id: str = wire(ID, default="")
    reason: str = wire(TEXT, default="")


@register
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
        check_same_length(where, midpoints=self.midpoints, left_feet=self.left_feet,
                           right_feet=self.right_feet, parents=self.parents)
        if n:
            expected_max = np.arange(n) - 1
            if parents[0] != -1 or bool((parents[1:] < 0).any()) or \
                    bool((parents > expected_max).any()):
                raise ProtocolError("must be -1 for vertex 0 and in [0, i) for vertex i",
                                    field=f"{where}.parents")
        if path.size and (int(path.min()) < 0 or int(path.max()) >= n):
            raise ProtocolError(f"indices must be in [0, {n})", field=f"{where}.path")


__all__ = ["Cancel", "FootPose", "Footstep", "FootstepPlan", "Goal", "GoalReply", "PlanAck",
           "PlannerTree", "Stance"]
