"""The referee's landings paired with the planned steps, and the landing errors.

The judge (:mod:`robot_sim.judge`) records every touch-down of each foot from
ground truth; here each planned step is paired with its foot's next landing,
leaving out the touch-downs of a support foot that only rocked on its edge.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from protocol import FootstepPlan
from runtime.angles import wrap_angle

ROCK_DISTANCE = 0.01  # [m] a "landing" this close to where the foot stood ...
ROCK_YAW_DEG = 2.0  # [deg] ... and turned less than this did not step: the foot rocked


@dataclass(frozen=True)
class LandingMatch:
    """Planned steps paired with the judge's landings."""

    landings: list[dict[str, Any]]  # the landing of each executed step, in plan order
    rocks: int  # touch-downs of a foot that had only rocked on its edge (no step)


def match_landings(start: dict[str, tuple[float, float, float, float]],
                   steps: list[tuple[str, float, float, float, float]],
                   landings: list[dict[str, Any]]) -> LandingMatch:
    """Pair each planned step (side, x, y, z, yaw) with that foot's next landing.

    A support foot that tips onto its edge lifts its sole centre off the ground
    and sets it down again: the judge sees a landing. Where such a landing lies
    within :data:`ROCK_DISTANCE` and :data:`ROCK_YAW_DEG` of the foot's previous
    pose, nearer to it than to the step's target, while the planned step moves the
    foot at least twice as far, it is counted as a rock
    and skipped, so it never shifts the pairing of the steps after it. Pairing
    stops at the first step without a landing.
    """
    by_side: dict[str, list[dict[str, Any]]] = {"left": [], "right": []}
    for landing in landings:
        by_side.setdefault(str(landing["side"]), []).append(landing)
    where = {side: tuple(float(v) for v in pose) for side, pose in start.items()}
    count = {"left": 0, "right": 0}
    matched: list[dict[str, Any]] = []
    rocks = 0
    for side, x, y, _z, yaw in steps:
        before = where[side]
        # only a step that moves the foot twice as far can be told from a rock
        moves = (math.dist((x, y), before[:2]) > 2.0 * ROCK_DISTANCE
                 or abs(math.degrees(wrap_angle(yaw - before[3])))
                 > 2.0 * ROCK_YAW_DEG)
        got = None
        while count[side] < len(by_side[side]):
            candidate = by_side[side][count[side]]
            count[side] += 1
            here = (candidate["x"], candidate["y"])
            stayed = (math.dist(here, before[:2]) <= ROCK_DISTANCE
                      and math.dist(here, before[:2]) < math.dist(here, (x, y))
                      and abs(math.degrees(wrap_angle(candidate["yaw"] - before[3])))
                      <= ROCK_YAW_DEG)
            if moves and stayed:
                rocks += 1
                continue
            got = candidate
            break
        if got is None:
            break
        matched.append(got)
        where[side] = (float(got["x"]), float(got["y"]), float(got["z"]), float(got["yaw"]))
    return LandingMatch(matched, rocks)


def footstep_errors(plan: FootstepPlan | None, landings: list[dict[str, Any]],
                    ) -> tuple[int, float, float]:
    """Steps executed and the largest position [m] and yaw [deg] landing errors.

    Each planned step is paired with its foot's next landing (:func:`match_landings`).
    """
    if plan is None:
        return 0, 0.0, 0.0
    steps = [(str(s.side), s.x, s.y, s.z, s.yaw) for s in plan.footsteps]
    start = {"left": (plan.start.left.x, plan.start.left.y, plan.start.left.z,
                      plan.start.left.yaw),
             "right": (plan.start.right.x, plan.start.right.y, plan.start.right.z,
                       plan.start.right.yaw)}
    matched = match_landings(start, steps, landings).landings
    worst, worst_yaw = 0.0, 0.0
    for (_, x, y, z, yaw), got in zip(steps, matched, strict=False):
        worst = max(worst, math.dist((x, y, z), (got["x"], got["y"], got["z"])))
        worst_yaw = max(worst_yaw,
                        abs(math.degrees(wrap_angle(yaw - got["yaw"]))))
    return len(matched), worst, worst_yaw


__all__ = ["ROCK_DISTANCE", "ROCK_YAW_DEG", "LandingMatch", "footstep_errors", "match_landings"]
