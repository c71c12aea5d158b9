"""``stairs sim replay DIR``: walk a stored run's plan again in one process; where it drifted.

A run directory of ``stairs sim run`` or ``bench/robustness.py`` holds
``scenario.toml`` and ``plan.json``. The replay spawns NAO in the scenario and
executes that plan with the walking controller in closed loop
(:func:`robot_sim.closed_loop.run_closed_loop`: no daemons, no bus, no
planner), so a failure can be studied, and a controller setting tried against
it, in seconds and reproducibly.

For each landing it prints the error against the plan split into the two
causes that a landing error can have:

- ``support``: how far the support foot stood from its own planned pose when
  the swing foot landed (slip accumulated by earlier steps);
- ``placement``: the landing's error relative to the support foot, against the
  plan's relative placement (what the step itself got wrong).

A robot that places every step well but slips a little on each shows small
placement errors and a support error that grows; only an external reference
(vision, replanning from the map) can correct that.

Exit 0 when the replay reached the end of the plan without falling and every
landing is within ``--tolerance`` of its plan, 1 otherwise, 2 on bad input.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from dataclasses import dataclass

import numpy as np

from robot_sim.closed_loop import Landing
from runtime.angles import wrap_angle

DEFAULT_TOLERANCE = 0.01  # [m] the robustness benchmark's landing criterion


@dataclass(frozen=True)
class LandingBreakdown:
    """One landing's error against its plan, split into support slip and placement."""

    index: int
    side: str
    error: float  # [m] horizontal distance, landed sole centre to planned
    support_error: float  # [m] support sole's distance from its planned pose
    placement_forward: float  # [m] relative placement error along the support sole
    placement_lateral: float  # [m] ... across it (positive: to the support sole's left)
    placement_yaw_deg: float  # [deg] relative heading error

    @property
    def placement_error(self) -> float:
        """[m] norm of the relative placement error."""
        return math.hypot(self.placement_forward, self.placement_lateral)


def _relative(frame: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """(forward [m], lateral [m], yaw [rad]) of ``pose`` in the frame of sole ``frame``."""
    c, s = math.cos(float(frame[3])), math.sin(float(frame[3]))
    dx, dy = float(pose[0] - frame[0]), float(pose[1] - frame[1])
    return np.array([c * dx + s * dy, -s * dx + c * dy,
                     wrap_angle(float(pose[3] - frame[3]))])


def landing_breakdown(start_left: np.ndarray, start_right: np.ndarray,
                      landings: list[Landing]) -> list[LandingBreakdown]:
    """Split each landing's error into support slip and relative placement.

    ``landings`` in execution order, each with the support sole measured at
    the instant it was recorded (:attr:`Landing.support`). The planned pose of
    the support foot is its last planned landing (or its start pose).
    """
    planned = {"left": np.asarray(start_left, dtype=float),
               "right": np.asarray(start_right, dtype=float)}
    out = []
    for landing in landings:
        other = "right" if landing.side == "left" else "left"
        support_planned = planned[other]
        support = landing.support if landing.support is not None else support_planned
        wanted = _relative(support_planned, landing.planned)
        got = _relative(support, landing.measured)
        delta = got - wanted
        out.append(LandingBreakdown(
            index=landing.index, side=landing.side,
            error=float(np.hypot(*(landing.measured[:2] - landing.planned[:2]))),
            support_error=float(np.hypot(*(support[:2] - support_planned[:2]))),
            placement_forward=float(delta[0]), placement_lateral=float(delta[1]),
            placement_yaw_deg=math.degrees(wrap_angle(float(delta[2])))))
        planned[landing.side] = np.asarray(landing.planned, dtype=float)
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the options of ``stairs sim replay``."""
    parser.add_argument("run_dir", metavar="DIR",
                        help="a run directory holding scenario.toml and plan.json")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="a walking-controller setting on top of the simulated NAO's "
                             "(repeatable), e.g. --set gait.timing.max_level_swing_speed=0.9")
    parser.add_argument("--delay", type=float, default=0.0,
                        help="stand this long before the walk starts [s]: outcomes that flip "
                             "with it are not robust")
    parser.add_argument("--tolerance", type=float, default=DEFAULT_TOLERANCE,
                        help="landing error that counts as a failure [m] (default 0.01)")
    parser.add_argument("--json", action="store_true",
                        help="print only the JSON summary")


def replay(args: argparse.Namespace) -> int:
    """Run ``stairs sim replay``; return the exit code."""
    from protocol.errors import InputError
    from protocol.scenario import load_scenario
    from robot_sim.closed_loop import run_closed_loop
    from runtime.config import load_config
    from runtime.gait.controller import SIMULATED_NAO, ControllerParams
    from runtime.gait.plan import load_plan

    scenario_path = os.path.join(args.run_dir, "scenario.toml")
    plan_path = os.path.join(args.run_dir, "plan.json")
    scenario = load_scenario(scenario_path)  # bad input: one-line errors before the sim starts
    params = load_config(ControllerParams, None, (*SIMULATED_NAO, *args.set))
    plan = load_plan(plan_path, default_apex=params.gait.swing.default_apex)
    if args.delay < 0.0:
        raise InputError(f"must be >= 0, got {args.delay}", field="--delay")
    if args.tolerance <= 0.0:
        raise InputError(f"must be > 0, got {args.tolerance}", field="--tolerance")
    result = run_closed_loop(scenario, plan, params=params, start_delay=args.delay)
    rows = landing_breakdown(plan.start_left, plan.start_right, result.landings)
    if not args.json:
        print(f"{'#':>3} {'foot':5} {'error':>7} {'support':>8} {'placement':>9} "
              f"{'fwd':>6} {'lat':>6} {'yaw':>6}   [mm, deg]")
        for row in rows:
            print(f"{row.index:3d} {row.side:5} {1e3 * row.error:7.1f} "
                  f"{1e3 * row.support_error:8.1f} {1e3 * row.placement_error:9.1f} "
                  f"{1e3 * row.placement_forward:+6.1f} {1e3 * row.placement_lateral:+6.1f} "
                  f"{row.placement_yaw_deg:+6.2f}")
    worst = max((row.error for row in rows), default=0.0)
    ok = (not result.fell and len(result.landings) == result.steps_planned
          and worst <= args.tolerance)
    summary = {
        **result.summary(), "ok": ok, "tolerance_m": args.tolerance,
        "max_support_error_m": round(max((r.support_error for r in rows), default=0.0), 5),
        "max_placement_error_m": round(max((r.placement_error for r in rows), default=0.0), 5),
    }
    print(json.dumps(summary))
    return 0 if ok else 1
