"""A footstep plan as the gait executes it: a start stance and footsteps in execution order.

It is read from the JSON document that ``stairs plan --json`` prints
(DESIGN 4.3) or built from a scenario's hand-written footsteps (DESIGN 4.2).
A pose is the sole centre (x [m], y [m], z [m], yaw [rad]). The plan and
footstep types are the runtime's one vocabulary (``runtime.footsteps``),
re-exported here for the gait's callers.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from typing import Any

import numpy as np

from protocol import FootstepPlan as PlanMessage
from protocol.checks import in_range, one_of
from protocol.errors import InputError, ProtocolError
from protocol.plan_json import plan_from_document
from runtime.angles import mean_angle
from runtime.footsteps import SIDES, Footstep, FootstepPlan
from runtime.footsteps_wire import plan_from_wire

DOCUMENT_PLAN_ID = "plan-file"  # a plan document holds no plan id; its message needs one


class PlanError(InputError):
    """A footstep plan that the gait cannot execute (names the field)."""


def plan_from_dict(document: Any, *, default_apex: float, source: str = "") -> FootstepPlan:
    """Validate a DESIGN 4.3 plan document (the output of ``stairs plan --json``).

    The document is read by its one reader, ``protocol.plan_json``; a footstep
    without ``swing_height`` swings ``default_apex`` [m] high.

    Raises:
        PlanError: Not a plan the gait can execute; names the document's field.
    """
    try:
        message = plan_from_document(document, plan_id=DOCUMENT_PLAN_ID,
                                     default_swing_height=default_apex, source=source)
    except ProtocolError as exc:
        raise PlanError(exc.detail, field=exc.field, source=exc.source) from None
    for i, step in enumerate(message.footsteps):  # the gait swings every foot it moves
        in_range(step.swing_height, f"footsteps[{i}].swing_height", gt=0.0, unit="m",
                 error=PlanError, source=source)
    return gait_plan_from(message)


def gait_plan_from(plan: PlanMessage) -> FootstepPlan:
    """The gait's plan of a FootstepPlan message (footsteps with their own apex).

    Raises:
        PlanError: A footstep of no side or with a pose not of 4 finite numbers.
    """
    gait = plan_from_wire(plan)
    _check_footsteps(gait.footsteps)
    return gait


def load_plan(path: str | os.PathLike[str], *, default_apex: float) -> FootstepPlan:
    """Read a plan JSON file (DESIGN 4.3)."""
    source = os.fspath(path)
    try:
        with open(source, encoding="utf-8") as handle:
            document = json.load(handle)
    except FileNotFoundError:
        raise PlanError("no such file", source=source) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise PlanError(f"cannot read ({exc})", source=source) from None
    except json.JSONDecodeError as exc:
        raise PlanError(f"not valid JSON ({exc.msg}, line {exc.lineno})",
                        source=source) from None
    return plan_from_dict(document, default_apex=default_apex, source=source)



def stance_midpoint(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """(x, y, z, yaw) [m, rad] midway between two soles, heading the mean of theirs."""
    mid = 0.5 * (np.asarray(left, dtype=np.float64) + np.asarray(right, dtype=np.float64))
    mid[3] = mean_angle(float(left[3]), float(right[3]))
    return mid


def rest_com(left: np.ndarray, right: np.ndarray, com_height: float) -> np.ndarray:
    """[m] The CoM at rest where the MPC starts: ``com_height`` over the soles' midpoint."""
    mid = 0.5 * (np.asarray(left[:3], dtype=np.float64) + np.asarray(right[:3], dtype=np.float64))
    return mid + np.array([0.0, 0.0, com_height])


def plan_from_steps(start_left: Iterable[float], start_right: Iterable[float],
                    steps: Iterable[tuple[str, Iterable[float]]], *,
                    apex: float) -> FootstepPlan:
    """A plan from (side, (x, y, z, yaw)) pairs, all with swing apex ``apex`` [m]."""
    footsteps = tuple(Footstep(side=side, pose=np.asarray(tuple(pose), dtype=np.float64),
                               swing_height=apex) for side, pose in steps)
    _check_footsteps(footsteps)
    return FootstepPlan(start_left=np.asarray(tuple(start_left), dtype=np.float64),
                        start_right=np.asarray(tuple(start_right), dtype=np.float64),
                        footsteps=footsteps)


def _check_footsteps(footsteps: tuple[Footstep, ...]) -> None:
    for i, step in enumerate(footsteps):
        one_of(step.side, SIDES, f"footsteps[{i}].side", error=PlanError)
        if step.pose.shape != (4,) or not np.all(np.isfinite(step.pose)):
            raise PlanError("must be 4 finite numbers (x, y, z, yaw)",
                            field=f"footsteps[{i}]")


def align_heights(plan: FootstepPlan, tolerance: float = 0.005) -> FootstepPlan:
    """The plan with its footstep heights shifted into the frame of its start stance.

    A plan's footsteps carry the map's heights and its start stance the robot's
    own estimate; a map built from depth is a few millimetres off (its floor at
    +2 mm, say), and a foot held 2 mm above the floor it stands on carries no
    load. The map's offset is read where it is unambiguous: footsteps within
    ``tolerance`` [m] of the height of the start stance are on the start level
    (a World of Stairs is horizontal patches), and their median difference is
    taken out of every footstep. Returns ``plan`` itself when nothing is level
    with the start.
    """
    start_z = 0.5 * float(plan.start_left[2] + plan.start_right[2])
    level = [float(step.pose[2]) - start_z for step in plan.footsteps
             if abs(float(step.pose[2]) - start_z) <= tolerance]
    if not level:
        return plan
    offset = float(np.median(level))
    if offset == 0.0:
        return plan
    steps = tuple(Footstep(side=step.side, pose=step.pose - np.array([0.0, 0.0, offset, 0.0]),
                           swing_height=step.swing_height, swing=step.swing)
                  for step in plan.footsteps)
    return FootstepPlan(start_left=plan.start_left, start_right=plan.start_right,
                        footsteps=steps)


__all__ = ["DOCUMENT_PLAN_ID", "SIDES", "Footstep", "FootstepPlan", "PlanError", "align_heights",
           "gait_plan_from", "load_plan", "plan_from_dict", "plan_from_steps"]
