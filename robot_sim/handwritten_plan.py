"""A scenario's hand-written ``[[footstep]]`` list as a footstep plan (DESIGN 4.2).

``stairs sim run`` sends such a plan straight to the gait instead of a goal to
the planner. Each step is held to the planner's own R1-R3 on the scenario's
ground-truth map first, so a hand-written plan obeys the same rules as a
planned one.
"""

from __future__ import annotations

import numpy as np

from protocol import FootstepPlan
from protocol.errors import ScenarioError
from protocol.messages import FootPose, Footstep, Side, Stance
from protocol.scenario import Scenario
from runtime.planning.config import PlannerConfig
from runtime.planning.feasibility_kernels import CODE_NAMES, CODE_OK
from runtime.planning.planner import Planner
from runtime.swing import swing_path


def _foot_pose(pose: np.ndarray) -> FootPose:
    x, y, z, yaw = (float(v) for v in pose)
    return FootPose(x=x, y=y, z=z, yaw=yaw)


def handwritten_plan(scenario: Scenario, left: np.ndarray, right: np.ndarray,
                     config: PlannerConfig | None = None) -> FootstepPlan:
    """The scenario's ``[[footstep]]`` list as a plan from where the feet are.

    Each step is checked against the ground-truth map with the planner's own
    R1-R3 (which also gives its swing apex), so a hand-written plan is held
    to the same rules as a planned one; the gait validates it once more.

    Raises:
        ScenarioError: A footstep breaks R1-R3, naming it.
    """
    config = config or PlannerConfig()
    checker = Planner(scenario.rasterise(), config).checker
    feet = {"left": np.asarray(left, dtype=np.float64), "right": np.asarray(right, float)}
    start = Stance(left=_foot_pose(feet["left"]), right=_foot_pose(feet["right"]))
    phases = np.linspace(0.0, 1.0, config.feasibility.swing_samples)
    steps = []
    for i, step in enumerate(scenario.footsteps):
        other = "right" if step.side == "left" else "left"
        code, z, apex = checker.check(feet[other], feet[step.side], step.x, step.y, step.yaw)
        if code != CODE_OK:
            raise ScenarioError(f"breaks {CODE_NAMES[code]} on the ground-truth map",
                                field=f"footstep[{i}]", source=scenario.path)
        target = np.array([step.x, step.y, z, step.yaw])
        steps.append(Footstep(side=Side(step.side), x=step.x, y=step.y, z=z, yaw=step.yaw,
                              swing_height=apex,
                              swing=swing_path(feet[step.side], target, apex, phases)[:, :3]))
        feet[step.side] = target
    return FootstepPlan(plan_id=f"{scenario.name}-handwritten"[:64], start=start,
                        footsteps=steps)


__all__ = ["handwritten_plan"]
