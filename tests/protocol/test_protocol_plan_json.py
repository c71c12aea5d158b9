"""The DESIGN 4.3 plan document converts to a FootstepPlan message and back."""

from __future__ import annotations

import json

import numpy as np
import pytest

import protocol as p
from protocol.plan_json import plan_from_document, plan_to_document
from protocol.vectors import examples


def test_plan_document_round_trip_through_json_text():
    plan = examples()["footstep_plan"][0]
    doc = plan_to_document(plan, tree_size=454, iterations=600, time_ms=331.0)
    text = json.dumps(doc, allow_nan=False)
    back = plan_from_document(json.loads(text), plan_id=plan.plan_id, goal_id=plan.goal_id)
    assert back == plan
    assert doc["protocol"] == p.PROTOCOL_VERSION and doc["status"] == "ok"
    assert doc["footsteps"][1]["side"] == "left"
    assert len(doc["footsteps"][1]["swing"]) == 3


def test_failed_document_holds_no_plan():
    doc = plan_to_document(None, status="failed", reason="no plan found")
    assert doc["footsteps"] == [] and doc["reason"] == "no plan found"
    with pytest.raises(p.ProtocolError, match="no plan"):
        plan_from_document(doc, plan_id="x")


@pytest.mark.parametrize(("change", "field"), [
    (lambda d: d["footsteps"][0].pop("x"), "footsteps[0].x"),
    (lambda d: d["footsteps"][1].update(z=float("nan")), "footsteps[1].z"),
    (lambda d: d["footsteps"][0].update(side="middle"), "footsteps[0].side"),
    (lambda d: d["footsteps"][0].update(swing_height=2.0), "footsteps[0].swing_height"),
    (lambda d: d["footsteps"][0].pop("swing_height"), "footsteps[0].swing_height"),
    (lambda d: d["footsteps"][0].update(swing=[[0, 1]]), "footsteps[0].swing"),
    (lambda d: d["start"].pop("left"), "start.left"),
])
def test_bad_documents_name_the_field(change, field):
    """The error names the document's field (not the message's), wherever it is caught."""
    doc = plan_to_document(examples()["footstep_plan"][0])
    change(doc)
    with pytest.raises(p.ProtocolError) as info:
        plan_from_document(doc, plan_id="x")
    assert info.value.field == field


def test_validate_checks_without_encoding():
    plan = examples()["footstep_plan"][0]
    p.validate(plan)
    plan.footsteps[0].swing = np.full((2, 3), np.nan)
    with pytest.raises(p.ProtocolError, match="swing"):
        p.validate(plan)


def test_a_hand_written_document_may_leave_out_status_yaw_swing_and_apex():
    doc = {"start": {"left": {"x": 0.0, "y": 0.05, "z": 0.0},
                     "right": {"x": 0.0, "y": -0.05, "z": 0.0}},
           "footsteps": [{"side": "left", "x": 0.1, "y": 0.05, "z": 0.0}]}
    plan = plan_from_document(doc, plan_id="hand", default_swing_height=0.03)
    assert plan.footsteps[0].swing_height == 0.03 and plan.footsteps[0].yaw == 0.0
    assert plan.footsteps[0].swing.shape == (0, 3) and plan.start.right.yaw == 0.0
