"""What stops a walk: a remaining step blocked beyond what map noise explains.

The planner daemon's block watch (:mod:`runtime.daemons.planner_walk`) checks the
steps left at every landing against :func:`blocking_config` and cuts the plan
before the first blocked one; these are its tolerances and margins.
"""

from __future__ import annotations

import dataclasses

from runtime.planning.config import PlannerConfig

BLOCK_SLACK_M = 0.03  # [m] a remaining step is blocked when the terrain breaks its R1-R3 by
#   more than this: the map's noise and a stair edge a cell off break them by millimetres
#   (the strict check then only replans), a box moved into the way by its height
CUT_AHEAD_STEPS = 2  # a cut joins the plan this many steps after the one just landed (the
#   next one may lift before the cut is validated), or at the blocked step if that is nearer
CUT_BODY_MARGIN_M = 0.05  # [m] the stances a cut keeps clear the body by this much more
WATCH_MARGIN_M = 0.45  # [m] the block watch's map reaches this far around the steps left (the
#   body box's corner 0.32 m from a sole centre, the swing's sweep, the fusion's neighbours)
# A Cancel stops after the step in progress, or after at most 2 more if the MPC cannot stop
# sooner (runtime.gait.controller.STOP_EXTRA_STEPS = 2): only a blocked step at least 3 after
# the one landed is surely not walked
STOP_LEAD_STEPS = 3


def blocking_config(config: PlannerConfig, slack: float = BLOCK_SLACK_M,
                    body_margin: float = 0.0) -> PlannerConfig:
    """``config`` with R1-R3 loosened by ``slack`` [m]: what only a real obstacle breaks.

    The body clearance's box (when on) shrinks by ``slack`` on every side and reaches
    ``slack`` higher up, then grows by ``body_margin`` [m] ahead and to the sides.

    The sole may straddle ``2 slack`` more of height, land ``slack`` higher or lower
    than R1 allows, and the terrain may reach ``slack`` into the swing (which keeps
    no horizontal margin); unknown cells block nothing (check them with
    ``unknown_breaks=False``: only what the camera saw stops the robot).
    """
    feas = config.feasibility
    # the body's box shrinks by the slack too (plans hug it: a map a few millimetres off
    # must not stop the robot), and grows by the margin asked for
    grow = body_margin - slack
    body = feas.body_half_width > 0.0 and feas.body_half_width + grow > 0.0
    return dataclasses.replace(config, feasibility=dataclasses.replace(
        feas, flatness_tolerance=feas.flatness_tolerance + slack, dz_max=feas.dz_max + slack,
        swing_tolerance=feas.swing_margin + slack, swing_clearance=0.0,
        unknown_blocks_swing=False,
        body_half_width=feas.body_half_width + grow if body else 0.0,
        body_front=max(0.0, feas.body_front + grow), body_back=max(0.0, feas.body_back - slack),
        body_height=feas.body_height + slack))
