"""Toe-off: the trailing foot of a long stance pivots on its toe instead of staying flat.

A riser crossing needs a long stance: the support toe stays behind the
riser and the landing heel beyond it, so the sole centres are a sole length
plus clearances apart (0.17 m for NAO's 0.15 m sole). From such a stance the
trailing leg cannot reach a flat foot once the CoM has moved over the front
foot: hip to ankle would be 0.22-0.26 m, NAO's leg is 0.203 m. Measured in
closed loop (``stairs sim replay`` of generated stair walks), the kinematic
controller then met the CoM task by pitching the torso back up to 12.6 deg
during the trailing swing; the body rocked on the support sole and the
support foot slipped 1.5-3 mm per crossing, which is most of the drift of
long stair walks.

With toe-off the trailing foot tracks its toe edge and lets its heel rise
(:meth:`runtime.kinematics.ik.WholeBodyIk.solve`'s ``toe_pivot``) at the start
of its swing, while the swing path lifts it clear of the riser; its pitch is
taken back gradually, so it lands flat on its planned pose. Measured on 15
stored generated stair and mixed walks (``stairs sim replay``, the same plans
both ways): 13 of 15 within 1 cm against 12 of 15, median worst landing 6.3
against 7.3 mm. Pivoting already in the double support before the lift-off
(the heel rising under load) pushed the body over the support foot: 3 of 3
such replays fell; releasing the pitch later in the swing (0.25-0.75 of it)
landed the foot 1-2 cm off its planned place relative to the support foot.
It is off by default: on the hand-written full-width 4 cm stairs of
``python -m robot_sim.gait_trials`` (3 start delays each) it fell 6 of 6 at the
first or second trailing crossing, against 2 falls in 6 without it, and the
stack benchmark on fresh seeds did not tell the two apart (12 of 16 against
13 of 16). What it shows is the mechanism; a toe-off that clears a 4 cm riser
needs its toe's path checked against the riser as the swing is (R3).

Pure functions of the plan and the schedule (no state).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from protocol.errors import ConfigError
from runtime.config import param
from runtime.gait.plan import FootstepPlan
from runtime.gait.schedule import GaitSchedule


@dataclass(frozen=True)
class ToeOffParams:
    """When the trailing foot pivots on its toe, and how its pitch comes back."""

    enabled: bool = param(
        False, doc="(ours) pivot the trailing foot of a long stance on its toe (false: the "
                   "feet stay flat, the thesis' kinematic controller). Off: the full-width "
                   "4 cm stair trials (python -m robot_sim.gait_trials) fell 6 of 6 with it "
                   "against 2 of 6 without")
    behind: float = param(
        0.12, unit="m", gt=0.0,
        doc="(ours) a foot this far behind its support foot (along the support sole) at "
            "lift-off toes off: the crossing stances (0.17 m) do, the level steps of at "
            "most 0.10 m do not")
    swing_share: float = param(
        0.1, ge=0.0, le=1.0,
        doc="(ours) share of the pitch task kept at lift-off (0 let the sole pitch 35 deg "
            "with the hip at its extension limit)")
    release_start: float = param(
        0.1, ge=0.0, le=1.0,
        doc="(ours) swing phase from which the share rises towards 1")
    release_end: float = param(
        0.4, ge=0.0, le=1.0,
        doc="(ours) swing phase from which the sole is held flat again (before the crossing "
            "path moves the foot forward in earnest, runtime.swing.LIFT_FRACTION = 0.25 to "
            "0.75, and long before the touch-down)")

    def validate(self) -> None:
        """The release must not end before it starts."""
        if self.release_end < self.release_start:
            raise ConfigError(f"must be >= release_start ({self.release_start}), got "
                              f"{self.release_end}", field="release_end")


def toe_off_steps(plan: FootstepPlan, behind: float) -> frozenset[int]:
    """Indices of the footsteps whose foot starts at least ``behind`` [m] behind its support.

    "Behind" is along the support sole's heading, from sole centre to sole centre.
    """
    feet = {"left": np.asarray(plan.start_left, dtype=float),
            "right": np.asarray(plan.start_right, dtype=float)}
    out = []
    for index, step in enumerate(plan.footsteps):
        support = feet["right" if step.side == "left" else "left"]
        start = feet[step.side]
        heading = float(support[3])
        forward = (math.cos(heading) * float(start[0] - support[0])
                   + math.sin(heading) * float(start[1] - support[1]))
        if forward <= -behind:
            out.append(index)
        feet[step.side] = np.asarray(step.pose, dtype=float)
    return frozenset(out)


def toe_pivot(schedule: GaitSchedule, t: float, steps: frozenset[int],
              params: ToeOffParams) -> dict[str, float] | None:
    """The IK's ``toe_pivot`` at plan time ``t`` [s]: side -> share of the pitch task kept.

    During the swing of a toe-off step the share is ``swing_share`` up to the
    phase ``release_start``, rises linearly to 1 at ``release_end``, and the
    full pose task holds from there on; elsewhere the feet stay flat (None).
    """
    if not params.enabled or not steps:
        return None
    swing = schedule.active_swing(t)
    if swing is None or swing.index not in steps:
        return None
    phase = (t - swing.t_lift) / max(swing.t_land - swing.t_lift, 1e-9)
    if phase >= params.release_end:
        return None
    span = max(params.release_end - params.release_start, 1e-9)
    u = min(max((phase - params.release_start) / span, 0.0), 1.0)
    return {swing.side: params.swing_share + (1.0 - params.swing_share) * u}
