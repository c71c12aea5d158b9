"""A hand-written plan sent straight to the gait: the copies sent are one plan, one answer."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest

from protocol import FootstepPlan, Keys, PlanAck
from protocol.messages import FootPose, Stance
from robot_sim.scenario_run import REFUSAL_GRACE_S, send_plan
from runtime.bus import Bus
from runtime.service import BusConfig, open_session

KEYS = Keys(robot="nao")
PLAN = FootstepPlan(plan_id="handwritten", start=Stance(
    left=FootPose(x=0.0, y=0.05, z=0.0, yaw=0.0), right=FootPose(x=0.0, y=-0.05, z=0.0, yaw=0.0)),
    footsteps=[])


@pytest.fixture
def bus() -> Iterator[Bus]:
    session = open_session(BusConfig())  # no endpoints, no scouting: this process alone
    try:
        yield Bus(session, KEYS, "test")
    finally:
        session.close()


def _gait(bus: Bus, on_copy: Any) -> list[FootstepPlan]:
    """A gait on the bus: ``on_copy(n, plan)`` gives the acks (accepted, reason) for copy n."""
    heard: list[FootstepPlan] = []
    acks = bus.publisher(KEYS.plan_ack, PlanAck)

    def on_plan(_envelope: Any, plan: FootstepPlan) -> None:
        heard.append(plan)
        for accepted, reason in on_copy(len(heard), plan):
            acks.put(PlanAck(plan_id=plan.plan_id, accepted=accepted, reason=reason))

    bus.subscribe(KEYS.plan, FootstepPlan, on_plan)
    return heard


def test_an_older_copy_dropped_for_a_newer_one_is_no_refusal(bus):
    # a loaded gait: the first copy waits in its one-plan queue unvalidated; the second
    # copy drops it (refused: superseded), is validated and accepted
    def loaded_gait(n: int, _plan: FootstepPlan) -> list[tuple[bool, str]]:
        return [] if n == 1 else [(False, "superseded: newer plans queued"), (True, "")]

    heard = _gait(bus, loaded_gait)
    sent: list[FootstepPlan] = []
    reply = send_plan(bus, KEYS, PLAN, sent, timeout_s=10.0)
    assert reply.accepted, reply.reason
    assert sent == [PLAN] and len(heard) == 2


def test_a_plan_the_gait_refuses_is_refused_with_its_reason(bus):
    def strict_gait(_n: int, _plan: FootstepPlan) -> list[tuple[bool, str]]:
        return [(False, "footstep 0: R2 breaks on the robot's map")]

    heard = _gait(bus, strict_gait)
    sent: list[FootstepPlan] = []
    reply = send_plan(bus, KEYS, PLAN, sent, timeout_s=10.0)
    assert not reply.accepted
    assert reply.reason == "footstep 0: R2 breaks on the robot's map"
    assert sent == [] and len(heard) == 1  # refused: no copy sent after the answer


def test_no_gait_no_acknowledgement(bus):
    reply = send_plan(bus, KEYS, PLAN, [], timeout_s=REFUSAL_GRACE_S)
    assert not reply.accepted and reply.reason == "the robot did not acknowledge"
