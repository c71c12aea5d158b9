"""Where a replan joins the plan being walked: the stances a plan passes through.

While a plan executes, a plan for the same goal whose start stance is one the
running plan still has ahead (within the start tolerance, the same foot moving
next, that step not yet lifted) is a replan: the gait joins it there
(``WalkingController.splice``) and walks on without stopping. Pure: the gait
daemon calls these off its control loop.
"""

from __future__ import annotations

import numpy as np

from runtime.angles import wrap_angle
from runtime.footsteps import FootstepPlan


def plan_stances(plan: FootstepPlan) -> tuple[np.ndarray, list[str]]:
    """The stance (left, right soles: 8 values) after each count of steps, and each step's side.

    ``stances[k]`` is where the feet stand once footsteps ``0 .. k-1`` are done.
    """
    feet = {"left": np.asarray(plan.start_left, float), "right": np.asarray(plan.start_right,
                                                                            float)}
    stances = [np.concatenate([feet["left"], feet["right"]])]
    for step in plan.footsteps:
        feet[step.side] = np.asarray(step.pose, dtype=np.float64)
        stances.append(np.concatenate([feet["left"], feet["right"]]))
    return np.asarray(stances), [step.side for step in plan.footsteps]


def continuation_index(stances: np.ndarray, sides: list[str], start: np.ndarray,
                       first_side: str | None, after: int, tolerance: float,
                       yaw_tolerance: float) -> int:
    """Where a new plan starting at stance ``start`` (8 values) joins the running one, or -1.

    The smallest k > ``after`` (the step under way or last landed) whose stance is
    within ``tolerance`` [m] and ``yaw_tolerance`` [rad] of ``start`` for both feet,
    and whose next step (if the running plan has one there) moves the same foot as
    the new plan's first step: the phases up to that step's lift-off are then the
    same in both plans, so switching changes nothing already under way. A plan that
    only extends the running one (k = its last stance) must come before its last
    step lifts off: after that the final double support, which brings the CoM to
    rest, is under way.
    """
    for k in range(max(after + 1, 0), len(stances)):
        if k == len(stances) - 1 and after > k - 2:
            break
        here = stances[k]
        close = all(float(np.linalg.norm(here[i:i + 3] - start[i:i + 3])) <= tolerance
                    and abs(wrap_angle(float(here[i + 3] - start[i + 3]))) <= yaw_tolerance
                    for i in (0, 4))
        if not close:
            continue
        if first_side is not None and k < len(sides) and sides[k] != first_side:
            continue
        return k
    return -1


__all__ = ["continuation_index", "plan_stances"]
