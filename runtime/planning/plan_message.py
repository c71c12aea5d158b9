"""A planning result as the protocol carries it: the FootstepPlan message and the plan document.

The planner daemon sends :func:`plan_message` (and the search tree,
:func:`tree_message`) on the bus; ``stairs plan --json``
prints :func:`result_document`, which ``protocol.plan_json`` (the document's
one writer) writes from the same message, so both carry the same plan.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from protocol import FootstepPlan, PlannerTree, Stance, validate
from protocol.message_base import MAX_TREE_VERTICES
from protocol.plan_json import plan_to_document
from runtime.capability import StepTiming
from runtime.footsteps import Stance as PlanStance
from runtime.footsteps_wire import footstep_to_wire, stance_to_wire
from runtime.planning.config import FootParams
from runtime.planning.model import PlanResult

DOCUMENT_PLAN_ID = "stairs-plan"  # the document holds no plan id; its message needs one


def stance_message(stance: PlanStance) -> Stance:
    """The protocol Stance of a planner stance (sole-centre poses)."""
    return stance_to_wire(stance.left, stance.right)


def plan_message(result: PlanResult, foot: FootParams, *, plan_id: str, goal_id: str = "",
                 timing: StepTiming | None = None) -> FootstepPlan:
    """The FootstepPlan message of a successful planning result (validated).

    Args:
        result: A result with ``ok`` true.
        foot: The sole box the plan was made for.
        plan_id: Id of the plan (non-empty).
        goal_id: The goal it answers.
        timing: The step timing the gait runs (the capability's ``[timing]``;
            None: the shipped default, the thesis' 0.30 + 0.18 s).

    Raises:
        ValueError: ``result`` holds no plan.
        ProtocolError: The plan does not fit the protocol (names the field).
    """
    timing = StepTiming() if timing is None else timing
    if not result.ok:
        raise ValueError(f"no plan to send: planning {result.status} ({result.reason})")
    plan = FootstepPlan(
        plan_id=plan_id, goal_id=goal_id, start=stance_message(result.start),
        footsteps=[footstep_to_wire(step) for step in result.footsteps],
        t_s=timing.step_duration, t_ss=timing.single_support, t_ds=timing.double_support,
        foot_length=foot.length, foot_width=foot.width)
    validate(plan)
    return plan


def result_document(result: PlanResult, foot: FootParams) -> dict[str, Any]:
    """The DESIGN 4.3 document of a planning result (``stairs plan --json``)."""
    stats = result.stats
    plan = plan_message(result, foot, plan_id=DOCUMENT_PLAN_ID) if result.ok else None
    return plan_to_document(plan, status=result.status, reason=result.reason,
                            tree_size=stats.tree_size, iterations=stats.iterations,
                            time_ms=stats.time_ms, start=stance_message(result.start),
                            foot_length=foot.length, foot_width=foot.width)


def tree_message(result: PlanResult, plan_id: str, goal_id: str) -> PlannerTree:
    """The planner tree as a message (vertices, parents, solution path)."""
    tree = result.tree
    # The first N vertices form a tree on their own (parents come first): an A*
    # search can outgrow the message's cap, and the viewer needs no more.
    n = min(tree.count, MAX_TREE_VERTICES)
    support, swing = tree.support[:n], tree.swing[:n]
    left_is_support = tree.support_left[:n].astype(bool)[:, None]
    left = np.where(left_is_support, support, swing)
    right = np.where(left_is_support, swing, support)
    heading = np.arctan2(np.sin(left[:, 3]) + np.sin(right[:, 3]),
                         np.cos(left[:, 3]) + np.cos(right[:, 3]))
    mid = np.column_stack([0.5 * (left[:, :3] + right[:, :3]), heading])
    return PlannerTree(plan_id=plan_id, goal_id=goal_id, midpoints=mid, left_feet=left,
                       right_feet=right, parents=tree.parent[:n].astype(np.int32),
                       path=np.asarray([v for v in result.vertices if v < n],
                                       dtype=np.int32))
