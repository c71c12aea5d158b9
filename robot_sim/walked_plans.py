"""What a walk is judged against: the plans the robot walked, step by step.

A replanned walk switches plans at a step boundary; each landing is judged
against the step of the plan that was executing when the foot landed, as the
gait reported it (GaitState's plan_id and step_index).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from protocol import FootstepPlan, GaitState
from protocol.messages import Footstep
from protocol.plan_json import plan_to_document


@dataclass
class WalkRecorder:
    """What a run hears of a walk: every plan sent, and the gait's progress through them.

    Its two methods are bus callbacks (``bus.subscribe(keys.plan, FootstepPlan,
    recorder.on_plan)``, likewise ``on_gait`` for GaitState); the lists are what
    :func:`judge_walk` takes.
    """

    plans: list[FootstepPlan] = field(default_factory=list)  # in the order heard
    progress: list[tuple[str, int]] = field(default_factory=list)  # (plan_id, step_index)

    def on_plan(self, _envelope: Any, plan: FootstepPlan) -> None:
        """A plan heard on the bus."""
        self.plans.append(plan)

    def on_gait(self, _envelope: Any, state: GaitState) -> None:
        """A GaitState: kept when its (plan_id, step_index) differs from the last kept."""
        here = (state.plan_id, state.step_index)
        if state.plan_id and (not self.progress or self.progress[-1] != here):
            self.progress.append(here)


@dataclass(frozen=True)
class WalkedPlans:
    """The plans of one walk as the judge sees them (:func:`judge_walk`)."""

    plan: FootstepPlan | None  # the last plan the robot walked (else the last one sent)
    judged: FootstepPlan | None  # each step from the plan executing when it was walked
    steps_planned: int  # steps walked under earlier plans + the whole of the last one
    plans_walked: int  # plans that walked a step (replans = plans_walked - 1)


def judge_walk(plans: list[FootstepPlan], progress: list[tuple[str, int]],
               out: Path) -> WalkedPlans:
    """What a walk is judged against; writes ``out/plan.json`` (and ``executed_plan.json``).

    ``plans`` as they were sent, ``progress`` the gait's (plan_id, step_index) as
    it changed (:func:`executed_plan`). ``plan.json`` is the last plan walked, as
    ``stairs plan --json`` prints one; a replanned walk also gets
    ``executed_plan.json``, the steps each landing is judged against.
    """
    by_id = {p.plan_id: p for p in plans}
    walked, plans_walked = executed_plan(by_id, progress)
    # the last plan the robot walked (a later one may have been refused or come too late)
    last = next((by_id[pid] for pid, i in reversed(progress) if pid in by_id and i >= 0), None)
    plan = last if last is not None else (plans[-1] if plans else None)
    if plan is not None:
        (out / "plan.json").write_text(json.dumps(plan_to_document(plan)) + "\n")
    replanned = walked is not None and plans_walked > 1
    if replanned:
        (out / "executed_plan.json").write_text(json.dumps(plan_to_document(walked)) + "\n")
    planned = len(plan.footsteps) if plan is not None else 0
    if walked is not None and last is not None:
        under_last = max((i + 1 for pid, i in progress if pid == last.plan_id), default=0)
        planned = len(walked.footsteps) - under_last + len(last.footsteps)
    return WalkedPlans(plan=plan, judged=walked if replanned else plan, steps_planned=planned,
                       plans_walked=plans_walked)


def executed_plan(plans: dict[str, FootstepPlan], progress: list[tuple[str, int]]
                  ) -> tuple[FootstepPlan | None, int]:
    """The steps the robot walked, each from the plan it was executing when it walked it.

    ``progress`` is the gait's (plan_id, step_index) in the order it reported them
    (GaitState: the step in the air or last landed, in the plan being executed). A
    replanned walk switches plans at a step boundary; its first step shows under the
    new plan's id. Returns a plan from the first plan's start with those steps, each
    planned step once, in order (gaps in the reports are filled: every step lasts far
    longer than a report period), and the number of plans that walked a step.
    """
    steps: list[Footstep] = []
    first: FootstepPlan | None = None
    last_plan, last_index = "", -1
    used = 0
    for plan_id, index in progress:
        plan = plans.get(plan_id)
        if plan is None or index < 0 or index >= len(plan.footsteps):
            continue
        if plan_id != last_plan:
            first = first or plan
            used += 1
            last_plan, last_index = plan_id, -1
        if index <= last_index:
            continue
        steps.extend(plan.footsteps[last_index + 1:index + 1])
        last_index = index
    if first is None:
        return None, 0
    return FootstepPlan(plan_id=first.plan_id, goal_id=first.goal_id, start=first.start,
                        footsteps=steps, t_s=first.t_s, t_ss=first.t_ss, t_ds=first.t_ds,
                        foot_length=first.foot_length, foot_width=first.foot_width), used


__all__ = ["WalkRecorder", "WalkedPlans", "executed_plan", "judge_walk"]
