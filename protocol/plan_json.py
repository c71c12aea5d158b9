"""The ``stairs plan --json`` document (DESIGN 4.3) to and from a FootstepPlan message.

The document::

    {"protocol": "1.0", "status": "ok" | "failed", "reason": str | null,
     "foot": {"length": m, "width": m},
     "start": {"left": P, "right": P},
     "footsteps": [{"side", "x", "y", "z", "yaw", "swing_height",
                    "swing": [[x, y, z], ...]}, ...],
     "tree_size": int, "iterations": int, "time_ms": float}

with ``P = {"x", "y", "z", "yaw"}``. Timing is not part of the document: a plan
read from it has the thesis timing unless told otherwise.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from protocol.codec import PROTOCOL_VERSION, validate
from protocol.errors import ProtocolError
from protocol.messages import FootPose, Footstep, FootstepPlan, Stance


def _pose_doc(pose: FootPose) -> dict[str, float]:
    return {"x": pose.x, "y": pose.y, "z": pose.z, "yaw": pose.yaw}


def plan_to_document(plan: FootstepPlan | None, *, status: str = "ok",
                     reason: str | None = None, tree_size: int = 0, iterations: int = 0,
                     time_ms: float = 0.0, start: Stance | None = None) -> dict[str, Any]:
    """DESIGN 4.3 document of ``plan`` (``None`` with ``status="failed"`` for no plan).

    Args:
        plan: The plan (validated first), or None when planning failed.
        status: "ok" or "failed".
        reason: Why planning failed (None on success).
        tree_size: RRT vertices.
        iterations: RRT iterations.
        time_ms: Planning time [ms].
        start: Start stance to report when ``plan`` is None.
    """
    if status not in ("ok", "failed"):
        raise ProtocolError(f"must be 'ok' or 'failed', got {status!r}", field="status")
    if plan is not None:
        validate(plan)
        start = plan.start
    doc: dict[str, Any] = {
        "protocol": PROTOCOL_VERSION,
        "status": status,
        "reason": reason,
        "foot": {"length": plan.foot_length if plan else 0.15,
                 "width": plan.foot_width if plan else 0.075},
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


def _get(doc: Any, key: str, where: str) -> Any:
    if not isinstance(doc, dict):
        raise ProtocolError("must be an object", field=where)
    if key not in doc:
        raise ProtocolError("missing", field=f"{where}.{key}" if where else key)
    return doc[key]


def _pose(doc: Any, where: str) -> FootPose:
    return FootPose(**{k: _get(doc, k, where) for k in ("x", "y", "z", "yaw")})


def plan_from_document(doc: Any, *, plan_id: str, goal_id: str = "",
                       t_s: float = 0.48, t_ss: float = 0.30,
                       t_ds: float = 0.18) -> FootstepPlan:
    """FootstepPlan message from a DESIGN 4.3 document (status must be "ok").

    Raises:
        ProtocolError: Not a usable plan document; the message names the field.
    """
    status = _get(doc, "status", "")
    if status != "ok":
        raise ProtocolError(f"the document holds no plan (status {status!r}, reason "
                            f"{doc.get('reason')!r})", field="status")
    start = _get(doc, "start", "")
    foot = doc.get("foot") or {}
    steps_doc = _get(doc, "footsteps", "")
    if not isinstance(steps_doc, list):
        raise ProtocolError("must be a list", field="footsteps")
    footsteps = []
    for i, step in enumerate(steps_doc):
        where = f"footsteps[{i}]"
        values = {k: _get(step, k, where) for k in ("side", "x", "y", "z", "yaw",
                                                     "swing_height")}
        swing = step.get("swing", [])
        try:
            swing_array = np.asarray(swing, dtype=np.float64).reshape(-1, 3) \
                if len(swing) else np.zeros((0, 3))
        except (TypeError, ValueError):
            raise ProtocolError("must be a list of [x, y, z]", field=f"{where}.swing") from None
        footsteps.append(Footstep(**values, swing=swing_array))
    plan = FootstepPlan(plan_id=plan_id, goal_id=goal_id,
                        start=Stance(left=_pose(_get(start, "left", "start"), "start.left"),
                                     right=_pose(_get(start, "right", "start"), "start.right")),
                        footsteps=footsteps, t_s=t_s, t_ss=t_ss, t_ds=t_ds,
                        foot_length=foot.get("length", 0.15), foot_width=foot.get("width", 0.075))
    validate(plan)
    return plan
