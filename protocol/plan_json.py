"""The plan document of ``stairs plan --json`` (DESIGN 4.3): its one writer and its one reader.

The document::

    {"protocol": "1.0", "status": "ok" | "failed", "reason": str | null,
     "foot": {"length": m, "width": m},
     "start": {"left": P, "right": P},
     "footsteps": [{"side", "x", "y", "z", "yaw", "swing_height",
                    "swing": [[x, y, z], ...]}, ...],
     "tree_size": int, "iterations": int, "time_ms": float}

with ``P = {"x", "y", "z", "yaw"}``. :func:`plan_to_document` writes it from a
FootstepPlan message (the planner's command line, the simulation harness);
:func:`plan_from_document` reads it into one (the gait's command line, tests).
Timing is not part of the document: a plan read from it has the FootstepPlan
record's default timing, and the gait that executes it runs its own.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from protocol.checks import finite_number, one_of
from protocol.codec import PROTOCOL_VERSION, validate
from protocol.errors import ProtocolError
from protocol.messages import FootPose, Footstep, FootstepPlan, Stance

SIDES = ("left", "right")
DEFAULT_FOOT_LENGTH = 0.15  # [m] NAO's sole box, when a document names no foot
DEFAULT_FOOT_WIDTH = 0.075  # [m]


def _pose_doc(pose: FootPose) -> dict[str, float]:
    return {"x": pose.x, "y": pose.y, "z": pose.z, "yaw": pose.yaw}


def plan_to_document(plan: FootstepPlan | None, *, status: str = "ok",
                     reason: str | None = None, tree_size: int = 0, iterations: int = 0,
                     time_ms: float = 0.0, start: Stance | None = None,
                     foot_length: float = DEFAULT_FOOT_LENGTH,
                     foot_width: float = DEFAULT_FOOT_WIDTH) -> dict[str, Any]:
    """DESIGN 4.3 document of ``plan`` (``None`` with ``status="failed"`` for no plan).

    Args:
        plan: The plan (validated first), or None when planning failed.
        status: "ok" or "failed".
        reason: Why planning failed (None on success).
        tree_size: RRT vertices.
        iterations: RRT iterations.
        time_ms: Planning time [ms].
        start: Start stance to report when ``plan`` is None.
        foot_length: Sole box length [m] to report when ``plan`` is None.
        foot_width: Sole box width [m] to report when ``plan`` is None.

    Raises:
        ProtocolError: An invalid plan or status.
    """
    if status not in ("ok", "failed"):
        raise ProtocolError(f"must be 'ok' or 'failed', got {status!r}", field="status")
    if plan is not None:
        validate(plan)
        start = plan.start
        foot_length, foot_width = plan.foot_length, plan.foot_width
    doc: dict[str, Any] = {
        "protocol": PROTOCOL_VERSION,
        "status": status,
        "reason": reason,
        "foot": {"length": foot_length, "width": foot_width},
        "start": ({"left": _pose_doc(start.left), "right": _pose_doc(start.right)}
                  if start is not None else None),
        "footsteps": [] if plan is None else [
            {"side": str(step.side.value if hasattr(step.side, "value") else step.side),
             "x": step.x, "y": step.y, "z": step.z, "yaw": step.yaw,
             "swing_height": step.swing_height,
             "swing": np.asarray(step.swing, dtype=np.float64).tolist()}
            for step in plan.footsteps],
        "tree_size": int(tree_size),
        "iterations": int(iterations),
        "time_ms": float(time_ms),
    }
    return doc


def _get(doc: Any, key: str, where: str, source: str) -> Any:
    if not isinstance(doc, Mapping):
        raise ProtocolError("must be an object", field=where, source=source)
    if key not in doc:
        raise ProtocolError("missing", field=f"{where}.{key}" if where else key, source=source)
    return doc[key]


def _number(value: Any, where: str, source: str) -> float:
    return finite_number(value, where, error=ProtocolError, source=source)


def _pose(doc: Any, where: str, source: str) -> FootPose:
    # a missing yaw is 0: a hand-written plan on a World of Stairs may leave it out
    yaw = doc.get("yaw", 0.0) if isinstance(doc, Mapping) else 0.0
    values = {k: _number(_get(doc, k, where, source), f"{where}.{k}", source)
              for k in ("x", "y", "z")}
    return FootPose(**values, yaw=_number(yaw, f"{where}.yaw", source))


def plan_from_document(doc: Any, *, plan_id: str, goal_id: str = "",
                       default_swing_height: float | None = None,
                       source: str = "") -> FootstepPlan:
    """FootstepPlan message from a DESIGN 4.3 document (status must be "ok").

    A hand-written document may leave out ``status`` (then "ok"), a pose's
    ``yaw`` (then 0), a footstep's ``swing`` (then not sampled) and, when
    ``default_swing_height`` is given, a footstep's ``swing_height``. The
    document holds no timing: the message has the FootstepPlan record's default
    (the gait reading a plan file runs its own timing).

    Args:
        doc: The parsed JSON document.
        plan_id: Id of the message (the document holds none).
        goal_id: The goal it answers.
        default_swing_height: Apex [m] of a footstep without ``swing_height``
            (None: the field is required).
        source: Where the document came from (named in errors).

    Raises:
        ProtocolError: Not a usable plan document; the error names the document's field.
    """
    if not isinstance(doc, Mapping):
        raise ProtocolError("must be a JSON object", source=source)
    status = doc.get("status", "ok")
    if status != "ok":
        raise ProtocolError(f"the document holds no plan (status {status!r}, reason "
                            f"{doc.get('reason')!r})", field="status", source=source)
    start = _get(doc, "start", "", source)
    foot = doc.get("foot") or {}
    steps_doc = _get(doc, "footsteps", "", source)
    if not isinstance(steps_doc, list):
        raise ProtocolError("must be a list", field="footsteps", source=source)
    footsteps = []
    for i, step in enumerate(steps_doc):
        where = f"footsteps[{i}]"
        side = _get(step, "side", where, source)
        one_of(side, SIDES, f"{where}.side", error=ProtocolError, source=source)
        pose = _pose(step, where, source)
        if "swing_height" in step or default_swing_height is None:
            swing_height = _number(_get(step, "swing_height", where, source),
                                   f"{where}.swing_height", source)
        else:
            swing_height = default_swing_height
        swing = step.get("swing", [])
        try:
            swing_array = np.asarray(swing, dtype=np.float64).reshape(-1, 3) \
                if len(swing) else np.zeros((0, 3))
        except (TypeError, ValueError):
            raise ProtocolError("must be a list of [x, y, z]", field=f"{where}.swing",
                                source=source) from None
        footsteps.append(Footstep(side=side, x=pose.x, y=pose.y, z=pose.z, yaw=pose.yaw,
                                  swing_height=swing_height, swing=swing_array))
    plan = FootstepPlan(plan_id=plan_id, goal_id=goal_id,
                        start=Stance(left=_pose(_get(start, "left", "start", source),
                                                "start.left", source),
                                     right=_pose(_get(start, "right", "start", source),
                                                 "start.right", source)),
                        footsteps=footsteps,
                        foot_length=foot.get("length", DEFAULT_FOOT_LENGTH),
                        foot_width=foot.get("width", DEFAULT_FOOT_WIDTH))
    try:
        validate(plan)
    except ProtocolError as exc:
        # name the document's field ("footsteps[2].swing_height"), not the message's
        field = exc.field.removeprefix(f"{FootstepPlan.TYPE}.")
        raise ProtocolError(exc.detail, field=field, source=source) from None
    return plan
