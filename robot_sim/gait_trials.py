"""Hard walking trials for the gait: turns in place, backward and sideways walking, stairs.

Each trial is a scenario plus a plan builder (a function of the robot's own
start soles, :data:`robot_sim.closed_loop.PlanBuilder`) and is run in closed
loop against the simulator, several times with different start delays: the
outcome of a walk on stiff contacts can flip with a 50 ms shift of the start,
so a trial passes only when every delay passes.

    python -m robot_sim.gait_trials                     # every trial, 3 start delays
    python -m robot_sim.gait_trials --trial turn-180-left --delays 0,0.05
    python -m robot_sim.gait_trials --set stabilizer.enabled=false   # open loop
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass

import numpy as np

from protocol.scenario import Scenario, parse_scenario
from robot_sim.closed_loop import (
    SOLE_LENGTH,
    ClosedLoopResult,
    PlanBuilder,
    flat_scenario,
    passed,
    run_closed_loop,
)
from robot_sim.nao import SimParams
from runtime.angles import wrap_angle
from runtime.config import load_config
from runtime.gait.controller import simulated_nao_params
from runtime.gait.plan import FootstepPlan, plan_from_steps

FLAT_APEX = 0.02  # [m] the planner's h_min
STAIR_APEX = 0.03  # [m]
STAIR_CLEARANCE = 0.01  # [m] toe behind a riser, heel beyond it


@dataclass(frozen=True)
class Trial:
    """A scenario and a plan to walk on it."""

    name: str
    scenario: Scenario
    build: PlanBuilder


def _midpoint(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    mid = 0.5 * (left + right)
    mid[3] = left[3] + 0.5 * wrap_angle(float(right[3] - left[3]))
    return mid


def _place(mid: np.ndarray, side: str, half_width: float, forward: float = 0.0
           ) -> np.ndarray:
    """A sole pose ``forward`` ahead of and ``half_width`` beside a midpoint pose."""
    yaw = float(mid[3])
    lateral = half_width if side == "left" else -half_width
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([mid[0] + c * forward - s * lateral, mid[1] + s * forward + c * lateral,
                     mid[2], yaw])


def turn_in_place(total: float, per_step: float = math.pi / 12, width: float = 0.11
                  ) -> PlanBuilder:
    """Turn ``total`` [rad] about the stance midpoint, ``per_step`` per stride.

    The foot on the side of the turn opens first, the other closes to it, as
    the planner's in-place turning primitives do.
    """
    strides = max(1, math.ceil(abs(total) / per_step - 1e-9))
    lead = "left" if total > 0 else "right"
    trail = "right" if lead == "left" else "left"

    def build(left: np.ndarray, right: np.ndarray) -> FootstepPlan:
        mid = _midpoint(left, right)
        steps = []
        for k in range(1, strides + 1):
            turned = mid.copy()
            turned[3] = mid[3] + total * k / strides
            for side in (lead, trail):
                steps.append((side, _place(turned, side, width / 2)))
        return plan_from_steps(left, right, steps, apex=FLAT_APEX)
    return build


def straight_walk(step: float, strides: int, lateral: float = 0.0, width: float = 0.11
                  ) -> PlanBuilder:
    """Walk ``strides`` strides of ``step`` [m] forward (negative: backward).

    Each stride also moves ``lateral`` [m] to the left (negative: right).
    """
    def build(left: np.ndarray, right: np.ndarray) -> FootstepPlan:
        mid = _midpoint(left, right)
        yaw = float(mid[3])
        c, s = math.cos(yaw), math.sin(yaw)
        steps = []
        if lateral >= 0.0:
            order = ("left", "right")
        else:
            order = ("right", "left")
        for k in range(1, strides + 1):
            moved = mid.copy()
            moved[0] += c * step * k - s * lateral * k
            moved[1] += s * step * k + c * lateral * k
            for side in order:
                steps.append((side, _place(moved, side, width / 2)))
        return plan_from_steps(left, right, steps, apex=FLAT_APEX)
    return build


def step_through_walk(step: float, strides: int, width: float = 0.11) -> PlanBuilder:
    """Walk forward ``step`` [m] per footstep, each foot passing the other.

    Every swing but the first and the last is ``2 * step`` long, as in the
    planner's plans on open floor; step-to trials never swing that far, so
    they cannot tell whether the level swing speed holds.
    """
    def build(left: np.ndarray, right: np.ndarray) -> FootstepPlan:
        mid = _midpoint(left, right)
        steps = []
        for k in range(1, 2 * strides + 1):
            side = "left" if k % 2 else "right"
            steps.append((side, _place(mid, side, width / 2, step * k)))
        # the last footstep (k = 2 * strides) is the right foot's: the left one closes
        steps.append(("left", _place(mid, "left", width / 2, step * 2 * strides)))
        return plan_from_steps(left, right, steps, apex=FLAT_APEX)
    return build


def walk_and_turn(step: float, turn: float, strides: int, width: float = 0.11) -> PlanBuilder:
    """Walk forward ``step`` [m] per stride while turning ``turn`` [rad] per stride."""
    def build(left: np.ndarray, right: np.ndarray) -> FootstepPlan:
        mid = _midpoint(left, right)
        steps = []
        for _ in range(strides):
            mid = mid.copy()
            mid[3] += turn
            c, s = math.cos(float(mid[3])), math.sin(float(mid[3]))
            mid[0] += c * step
            mid[1] += s * step
            for side in (("left", "right") if turn >= 0 else ("right", "left")):
                steps.append((side, _place(mid, side, width / 2)))
        return plan_from_steps(left, right, steps, apex=FLAT_APEX)
    return build


def stairs_scenario(riser: float, tread: float, count: int, down: bool = False,
                    first_edge: float = SOLE_LENGTH / 2 + STAIR_CLEARANCE) -> Scenario:
    """Full-width stairs along +x: ``count`` risers of ``riser`` [m], treads ``tread`` [m].

    Up: the first riser's edge is ``first_edge`` ahead of the start sole
    centres. Down: the robot starts on the top landing, which ends there.
    """
    patches = []
    for k in range(count):
        if down:
            height = riser * (count - k)
            start = first_edge - 1.0 if k == 0 else first_edge + (k - 1) * tread
            end = first_edge + k * tread
        else:
            height = riser * (k + 1)
            start = first_edge + k * tread
            end = start + (tread if k < count - 1 else 1.0)
        patches.append({"center": [0.5 * (start + end), 0.0], "size": [end - start, 2.0],
                        "height": round(height, 4)})
    return parse_scenario({"name": f"stairs-{'down' if down else 'up'}-{riser * 100:.0f}cm-"
                                   f"{tread * 100:.0f}cm",
                           "robot": {"start": [0.0, 0.0, 0.0]},
                           "goal": {"position": [first_edge + count * tread, 0.0]},
                           "map": {"source": "ground-truth"}, "patch": patches})


def stairs_walk(scenario: Scenario, riser: float, tread: float, count: int,
                down: bool = False, width: float = 0.11,
                first_edge: float = SOLE_LENGTH / 2 + STAIR_CLEARANCE,
                tread_step: float = 0.10) -> PlanBuilder:
    """Step-to over full-width stairs with the shortest crossings the treads allow.

    The left foot leads every crossing from the far end of a tread (toe
    ``STAIR_CLEARANCE`` behind the riser) to just beyond it (heel the same
    clearance past it): a sole length plus two clearances, the capability's
    ``forward_max``; the right foot closes beside it. Where a tread is deeper,
    both feet walk it step-to in steps of at most ``tread_step`` [m] first, so
    no swing is longer than the crossing (config/capability.toml: swing
    ``length_max``).
    """
    near = SOLE_LENGTH / 2 + STAIR_CLEARANCE  # [m] sole centre beyond a riser edge
    def build(left: np.ndarray, right: np.ndarray) -> FootstepPlan:
        mid = _midpoint(left, right)
        steps = []
        position = 0.0  # [m] both soles' forward position (step-to)
        height = riser * count if down else 0.0
        for k in range(1, count + 1):
            edge = first_edge + (k - 1) * tread
            far = edge - near  # [m] the sole centre with its toe behind this riser
            walk = far - position
            strides = math.ceil(walk / tread_step - 1e-9) if walk > 1e-9 else 0
            for j in range(1, strides + 1):
                position_j = position + walk * j / strides
                for side in ("left", "right"):
                    pose = _place(mid, side, width / 2, position_j)
                    pose[2] = height
                    steps.append((side, pose))
            position = edge + near
            height = riser * (count - k) if down else riser * k
            for side in ("left", "right"):
                pose = _place(mid, side, width / 2, position)
                pose[2] = height
                steps.append((side, pose))
        return plan_from_steps(left, right, steps, apex=STAIR_APEX)
    _ = scenario
    return build


def trials() -> list[Trial]:
    """The catalogue of hard trials."""
    flat = flat_scenario()
    out = [
        Trial("turn-180-left", flat, turn_in_place(math.pi)),
        Trial("turn-180-right", flat, turn_in_place(-math.pi)),
        Trial("backward-6cm", flat, straight_walk(-0.06, 5)),
        Trial("sideways-left-4cm", flat, straight_walk(0.0, 5, lateral=0.04)),
        Trial("sideways-right-4cm", flat, straight_walk(0.0, 5, lateral=-0.04)),
        Trial("forward-10cm", flat, straight_walk(0.10, 6)),
        Trial("arc-8cm-15deg", flat, walk_and_turn(0.08, math.pi / 12, 6)),
        Trial("step-through-10cm", flat, step_through_walk(0.10, 4)),
    ]
    for riser, tread in ((0.02, 0.20), (0.04, 0.20), (0.04, 0.30)):
        up = stairs_scenario(riser, tread, 3)
        out.append(Trial(up.name, up, stairs_walk(up, riser, tread, 3)))
    down = stairs_scenario(0.04, 0.25, 2, down=True)
    out.append(Trial(down.name, down, stairs_walk(down, 0.04, 0.25, 2, down=True)))
    return out


def run_trial(trial: Trial, delay: float, overrides: tuple[str, ...] = (),
              sim_overrides: tuple[str, ...] = ()) -> ClosedLoopResult:
    """One closed-loop run of ``trial`` with the plan started ``delay`` [s] late.

    ``overrides`` set controller parameters, ``sim_overrides`` simulator ones
    (``KEY=VALUE`` each).
    """
    params = simulated_nao_params(overrides)
    sim_params = load_config(SimParams, None, sim_overrides)
    return run_closed_loop(trial.scenario, trial.build, params=params, sim_params=sim_params,
                           start_delay=delay)


def main(argv: list[str] | None = None) -> int:
    """Run the trials and print one row per run, then a JSON summary."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trial", action="append", help="trial name (repeatable; default all)")
    parser.add_argument("--delays", default="0,0.03,0.07", help="start delays [s]")
    parser.add_argument("--set", action="append", default=[], dest="overrides",
                        metavar="KEY=VALUE", help="controller setting (repeatable)")
    parser.add_argument("--sim-set", action="append", default=[], dest="sim_overrides",
                        metavar="KEY=VALUE", help="simulator setting (repeatable)")
    args = parser.parse_args(argv)
    chosen = [t for t in trials() if not args.trial or t.name in args.trial]
    delays = [float(v) for v in args.delays.split(",")]
    passes = 0
    runs = 0
    fails: list[str] = []
    started = time.perf_counter()
    for trial in chosen:
        for delay in delays:
            result = run_trial(trial, delay, tuple(args.overrides), tuple(args.sim_overrides))
            ok = passed(result)
            runs += 1
            passes += ok
            if not ok:
                fails.append(f"{trial.name}@{delay}")
            print(f"{trial.name:24s} delay {delay:4.2f}  {'PASS' if ok else 'FAIL'}  "
                  f"fell {result.fell!s:5s} steps {len(result.landings)}/{result.steps_planned} "
                  f"tilt {result.max_torso_tilt_deg:5.1f} err {result.max_position_error:.4f} "
                  f"yaw {result.max_yaw_error_deg:4.1f} {result.fall_reason}", flush=True)
    print(json.dumps({"runs": runs, "passed": passes, "failed": fails,
                      "wall_s": round(time.perf_counter() - started, 1)}))
    return 0 if passes == runs else 1


if __name__ == "__main__":
    sys.exit(main())
