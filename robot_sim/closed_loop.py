"""Closed loop in one process: the simulated NAO driven by runtime's walking controller.

Wiring only (no control logic here): each control period the controller
turns the plan into joint targets, the simulator applies them for 10 ms
(lockstep) and returns the sensor state. Ground truth is read here only to
*judge* the run (falls, torso tilt, where each foot really landed), never
passed to the controller.

    python -m robot_sim.closed_loop --scenario config/scenarios/simple-staircase-4cm.toml \
        --out /tmp/run            # writes /tmp/run/closed_loop.png and summary.json
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from protocol.scenario import Scenario, load_scenario, parse_scenario
from robot_sim.nao import NaoSim, SimParams
from runtime.angles import wrap_angle
from runtime.gait.balance import HeadingDrift
from runtime.gait.controller import ControllerParams, WalkingController, simulated_nao_params
from runtime.gait.plan import FootstepPlan, plan_from_steps
from runtime.gait.plot import plot_gait
from runtime.kinematics.ik import WholeBodyIk

SOLE_LENGTH = 0.15  # [m]
STEP_CLEARANCE = 0.01  # [m] support toe behind the riser, landing heel beyond it


@dataclass(frozen=True)
class Landing:
    """Where a foot came down against where it was planned (ground truth)."""

    index: int
    side: str
    planned: np.ndarray  # (4,) x, y, z, yaw
    measured: np.ndarray  # (4,)
    support: np.ndarray | None = None  # (4,) the other sole, measured at the same instant

    @property
    def position_error(self) -> float:
        """3D distance [m] between planned and measured sole centre."""
        return float(np.linalg.norm(self.measured[:3] - self.planned[:3]))

    @property
    def yaw_error_deg(self) -> float:
        """Heading error [deg]."""
        return abs(math.degrees(wrap_angle(float(self.measured[3] - self.planned[3]))))


@dataclass
class ClosedLoopResult:
    """What happened in one closed-loop run."""

    scenario: str
    fell: bool
    fall_reason: str
    finished: bool
    max_torso_tilt_deg: float
    landings: list[Landing]
    steps_planned: int
    sim_time_s: float
    qp_failures: int
    log: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def max_position_error(self) -> float:
        """Largest landing position error [m] (0 if nothing landed)."""
        return max((lnd.position_error for lnd in self.landings), default=0.0)

    @property
    def max_yaw_error_deg(self) -> float:
        """Largest landing yaw error [deg]."""
        return max((lnd.yaw_error_deg for lnd in self.landings), default=0.0)

    def summary(self) -> dict[str, object]:
        """JSON-friendly summary."""
        return {"scenario": self.scenario, "fell": self.fell, "fall_reason": self.fall_reason,
                "finished": self.finished, "steps_planned": self.steps_planned,
                "steps_executed": len(self.landings),
                "max_torso_tilt_deg": round(self.max_torso_tilt_deg, 3),
                "max_footstep_error_m": round(self.max_position_error, 5),
                "max_footstep_yaw_error_deg": round(self.max_yaw_error_deg, 3),
                "sim_time_s": round(self.sim_time_s, 3), "qp_failures": self.qp_failures}


def stance_midpoint(scenario: Scenario) -> np.ndarray:
    """(x, y, z, yaw) of the start sole midpoint as the scenario states it."""
    return np.array(scenario.start_midpoint())


def scenario_plan(scenario: Scenario, params: ControllerParams,
                  joint_positions: np.ndarray) -> FootstepPlan:
    """The scenario's hand-written footsteps, starting from the robot's own stance."""
    ik = WholeBodyIk(params.kinematics, joint_positions, stance_midpoint(scenario),
                     params.gait.timing.control_period)
    steps = [(s.side, (s.x, s.y, s.z, s.yaw)) for s in scenario.footsteps]
    return plan_from_steps(ik.sole_pose("left"), ik.sole_pose("right"), steps,
                           apex=params.gait.swing.default_apex)


PlanBuilder = Callable[[np.ndarray, np.ndarray], FootstepPlan]
"""Builds a plan from the robot's own start soles (left, right), (x, y, z, yaw) each."""


def run_closed_loop(scenario: Scenario, plan: FootstepPlan | PlanBuilder | None = None, *,
                    params: ControllerParams | None = None,
                    sim_params: SimParams | None = None,
                    max_time: float | None = None,
                    start_delay: float = 0.0) -> ClosedLoopResult:
    """Spawn NAO in ``scenario`` and execute ``plan`` (default: the scenario's footsteps).

    ``plan`` may also be a function of the start soles (left, right) that the
    controller's kinematics sees at spawn (:data:`PlanBuilder`).
    ``params`` default: :func:`runtime.gait.controller.simulated_nao_params`.
    ``start_delay`` [s]: the robot stands this long (holding its stance targets)
    before the controller starts: outcomes that flip with it are not robust.
    """
    params = params or simulated_nao_params()
    with NaoSim(scenario, sim_params) as sim:
        hold = sim.joint_targets
        drift = HeadingDrift()  # as the gait daemon measures it while the robot stands
        for k in range(round(start_delay / sim.params.control_period)):
            standing = sim.step_control(hold)
            drift.add(k * sim.params.control_period, standing.imu_quaternion)
        state = sim.read_state()
        if plan is None:
            plan = scenario_plan(scenario, params, state.q)
        elif callable(plan):
            ik = WholeBodyIk(params.kinematics, state.q, stance_midpoint(scenario),
                             params.gait.timing.control_period)
            plan = plan(ik.sole_pose("left"), ik.sole_pose("right"))
        controller = WalkingController(plan, params, state.q, stance_midpoint(scenario),
                                       heading_rate=drift.rate())
        schedule = controller.generator.schedule
        swings = schedule.landings()
        settle = params.gait.timing.double_support
        pending = sorted(swings, key=lambda s: s.t_land)
        landings: list[Landing] = []
        limit = max_time if max_time is not None else (
            params.prepare_time + schedule.duration + params.settle_time + 1.0) + sim.t
        max_tilt = 0.0
        log: dict[str, list[np.ndarray]] = {k: [] for k in (
            "t", "com", "zmp", "left_foot", "right_foot", "support", "com_measured",
            "left_measured", "right_measured", "tilt_deg", "com_estimated", "zmp_measured",
            "com_command", "com_model", "foot_height_difference", "joint_error")}
        while not controller.finished and sim.t < limit:
            out = controller.tick(state.q, state.imu_quaternion, state.fsr_left, state.fsr_right,
                                  state.gyro)
            state = sim.step_control(out.joint_targets)
            joint_error = state.q - sim.joint_targets
            truth = sim.ground_truth()
            max_tilt = max(max_tilt, truth.torso_tilt_deg)
            if out.reference is not None:
                ref = out.reference
                log["t"].append(np.array(ref.t))
                log["com"].append(ref.com)
                log["zmp"].append(ref.zmp)
                log["left_foot"].append(ref.left_foot)
                log["right_foot"].append(ref.right_foot)
                log["support"].append(np.array(ref.support))
                log["com_measured"].append(truth.com)
                log["left_measured"].append(truth.soles["left"].xyz_yaw())
                log["right_measured"].append(truth.soles["right"].xyz_yaw())
                log["tilt_deg"].append(np.array(truth.torso_tilt_deg))
                balance, correction = controller.last_balance, controller.last_correction
                nan3 = np.full(3, np.nan)
                log["com_estimated"].append(balance.com if balance is not None else nan3)
                log["zmp_measured"].append(balance.zmp if balance is not None
                                           and balance.zmp is not None else nan3)
                log["com_command"].append(out.com_target)
                log["joint_error"].append(joint_error)
                log["com_model"].append(controller.ik.com())
                log["foot_height_difference"].append(np.array(
                    correction.foot_height["left"] - correction.foot_height["right"]
                    if correction is not None else 0.0))
                while pending and ref.t >= pending[0].t_land + settle - 1e-9:
                    swing = pending.pop(0)
                    other = "right" if swing.side == "left" else "left"
                    landings.append(Landing(swing.index, swing.side, swing.end.copy(),
                                            truth.soles[swing.side].xyz_yaw(),
                                            truth.soles[other].xyz_yaw()))
            if state.fallen:
                break
        fall = sim.fall
        return ClosedLoopResult(
            scenario=scenario.name, fell=fall is not None,
            fall_reason=fall.reason if fall is not None else "",
            finished=controller.finished, max_torso_tilt_deg=max_tilt, landings=landings,
            steps_planned=len(plan.footsteps), sim_time_s=sim.t,
            qp_failures=controller.generator.mpc.stats.failures,
            log={k: np.array(v) for k, v in log.items()})


def step_up_scenario(riser: float, step: float, width: float = 0.11) -> Scenario:
    """Both feet climb one full-width riser of ``riser`` [m] in a step-to.

    The left foot lands ``step`` [m] ahead on top, the right joins it. The riser
    stands 1 cm ahead of the start toes; a step shorter than a sole length plus
    2 cm would put the left heel on the riser edge and is rejected.
    """
    if step < SOLE_LENGTH + 2 * STEP_CLEARANCE - 1e-9:
        raise ValueError(f"step {step} m cannot clear the riser with a {SOLE_LENGTH} m sole")
    edge = SOLE_LENGTH / 2 + STEP_CLEARANCE
    half = width / 2
    return parse_scenario({
        "name": f"step-up-{riser * 100:.0f}cm-{step * 100:.0f}cm",
        "robot": {"start": [0.0, 0.0, 0.0]},
        "goal": {"position": [step, 0.0]},
        "map": {"source": "ground-truth"},
        "patch": [{"center": [edge + 0.5, 0.0], "size": [1.0, 1.0], "height": riser}],
        "footstep": [{"side": "left", "x": step, "y": half, "z": riser},
                     {"side": "right", "x": step, "y": -half, "z": riser}],
    })


def passed(result: ClosedLoopResult, position_tolerance: float = 0.01,
           yaw_tolerance_deg: float = 3.0, tilt_limit_deg: float = 15.0) -> bool:
    """The acceptance of the gait tests: no fall, upright, every foot where planned.

    ``tilt_limit_deg``: the torso leans 10-13 deg into a 17 cm step across a riser (the
    whole-body IK's low torso weight lets it when the legs are near full stretch); flat
    walks stay under 2 deg.
    """
    return (not result.fell and result.finished and result.max_torso_tilt_deg < tilt_limit_deg
            and len(result.landings) == result.steps_planned
            and result.max_position_error < position_tolerance
            and result.max_yaw_error_deg < yaw_tolerance_deg)


def step_up_sweep(riser: float, steps: list[float]) -> list[dict[str, object]]:
    """Run :func:`step_up_scenario` for each step length.

    Returns one summary per step, with ``step_m`` and ``passes_gait_criteria``
    (:func:`passed`) added.
    """
    out = []
    for step in steps:
        result = run_closed_loop(step_up_scenario(riser, step))
        out.append({"step_m": step, "passes_gait_criteria": passed(result), **result.summary()})
    return out


PRIMITIVE_X = (-0.06, 0.0, 0.06, 0.08, 0.10, 0.135, 0.17)  # [m] thesis eq. 3.2 + default's
PRIMITIVE_Y = (0.11, 0.12)  # [m]
PRIMITIVE_YAW = (0.0, math.pi / 12.0)  # [rad]
NEUTRAL = (0.0, 0.11, 0.0)  # feet side by side, parallel
FLAT_APEX = 0.02  # [m] the planner's h_min
RISER_APEX = 0.03  # [m] SwingParams.default_apex
RISER_EDGE = SOLE_LENGTH / 2 + STEP_CLEARANCE  # [m] ahead of the start sole centres


def _relative(support: np.ndarray, offset: tuple[float, float, float], left: bool
              ) -> np.ndarray:
    """The pose of a primitive (left-swing convention; mirrored for the right foot)."""
    dx, dy, dyaw = offset
    if not left:
        dy, dyaw = -dy, -dyaw
    c, s = math.cos(float(support[3])), math.sin(float(support[3]))
    return np.array([support[0] + c * dx - s * dy, support[1] + s * dx + c * dy,
                     support[2], support[3] + dyaw])


PATTERNS = ("walk", "step-to")


def primitive_sequence(primitive: tuple[float, float, float], pattern: str = "walk"
                       ) -> list[tuple[str, tuple[float, float, float]]]:
    """Six footsteps exercising ``primitive`` with both feet.

    ``walk``: every step is the primitive (each swing covers it twice, as when
    the planner repeats it). ``step-to``: the primitive alternates with the
    neutral step and a step in place (each swing covers it once).
    """
    p, n = primitive, NEUTRAL
    if pattern == "walk":
        return [("left", p), ("right", p)] * 3
    return [("left", p), ("right", n), ("left", n), ("right", p), ("left", n), ("right", n)]


def primitive_plan_builder(primitive: tuple[float, float, float], riser: float = 0.0,
                           pattern: str = "walk") -> PlanBuilder:
    """Plan builder for :func:`primitive_sequence`.

    A riser of ``riser`` [m] at :data:`RISER_EDGE` lifts every foothold beyond it.
    Swing apex: the planner's lowest (h_min, 2 cm) on flat ground, the gait's
    default for hand-written steps (3 cm) up a riser.
    """
    apex = RISER_APEX if riser > 0.0 else FLAT_APEX
    def build(left: np.ndarray, right: np.ndarray) -> FootstepPlan:
        feet = {"left": left.copy(), "right": right.copy()}
        steps = []
        for side, offset in primitive_sequence(primitive, pattern):
            support = feet["right" if side == "left" else "left"]
            pose = _relative(support, offset, side == "left")
            pose[2] = riser if riser > 0.0 and pose[0] > RISER_EDGE else 0.0
            feet[side] = pose
            steps.append((side, pose))
        return plan_from_steps(left, right, steps, apex=apex)
    return build


def riser_possible(primitive: tuple[float, float, float]) -> bool:
    """Whether the first step of :func:`primitive_sequence` can cross the riser.

    The start toes are STEP_CLEARANCE behind the edge; the landing sole (a
    rotated 150 x 75 mm box) must be wholly beyond it with the same clearance.
    """
    dx, _, dyaw = primitive
    half_l, half_w = SOLE_LENGTH / 2, 0.075 / 2
    heel = dx - half_l * math.cos(dyaw) - half_w * abs(math.sin(dyaw))
    return heel >= RISER_EDGE + STEP_CLEARANCE - 1e-9


def flat_scenario() -> Scenario:
    """Flat ground, robot at the origin."""
    return parse_scenario({"name": "flat", "robot": {"start": [0.0, 0.0, 0.0]},
                           "goal": {"position": [1.0, 0.0]}, "map": {"source": "ground-truth"}})


def riser_scenario(riser: float) -> Scenario:
    """One full-width riser of ``riser`` [m], :data:`RISER_EDGE` ahead of the start."""
    return parse_scenario({
        "name": f"riser-{riser * 100:.0f}cm", "robot": {"start": [0.0, 0.0, 0.0]},
        "goal": {"position": [1.0, 0.0]}, "map": {"source": "ground-truth"},
        "patch": [{"center": [RISER_EDGE + 1.0, 0.0], "size": [2.0, 2.0], "height": riser}]})


def primitive_sweep(risers: tuple[float, ...] = (0.0, 0.02, 0.04),
                    xs: tuple[float, ...] = PRIMITIVE_X, ys: tuple[float, ...] = PRIMITIVE_Y,
                    yaws: tuple[float, ...] = PRIMITIVE_YAW,
                    patterns: tuple[str, ...] = PATTERNS,
                    params: ControllerParams | None = None) -> list[dict[str, object]]:
    """Walk :func:`primitive_sequence` of each primitive and pattern, flat and up each riser.

    A riser is tried only where :func:`riser_possible`. Returns one row per
    run: the primitive, the riser, fall, max tilt, max landing errors and
    whether it passes the gait criteria (:func:`passed`).
    """
    rows = []
    for riser in risers:
        scenario = riser_scenario(riser) if riser > 0.0 else flat_scenario()
        for x, y, yaw, pattern in itertools.product(xs, ys, yaws, patterns):
            primitive = (x, y, yaw)
            if riser > 0.0 and not riser_possible(primitive):
                continue
            result = run_closed_loop(scenario, primitive_plan_builder(primitive, riser, pattern),
                                     params=params)
            rows.append({
                "x_m": x, "y_m": y, "yaw_deg": round(math.degrees(yaw), 1),
                "pattern": pattern,
                "riser_m": riser, "fell": result.fell,
                "steps": f"{len(result.landings)}/{result.steps_planned}",
                "max_tilt_deg": round(result.max_torso_tilt_deg, 1),
                "max_landing_error_m": round(result.max_position_error, 4),
                "max_yaw_error_deg": round(result.max_yaw_error_deg, 1),
                "passes": passed(result)})
    return rows


def _table(rows: list[dict[str, object]]) -> str:
    head = ("x_m", "y_m", "yaw_deg", "pattern", "riser_m", "fell", "steps", "max_tilt_deg",
            "max_landing_error_m", "max_yaw_error_deg", "passes")
    lines = [" ".join(f"{h:>9s}" for h in ("x", "y", "yaw", "pattern", "riser", "fell", "steps",
                                            "tilt_deg", "err_m", "yaw_err", "pass"))]
    for row in rows:
        lines.append(" ".join(f"{row[h]!s:>9s}" for h in head))
    return "\n".join(lines)


def write_plot(result: ClosedLoopResult, path: str | os.PathLike[str]) -> None:
    """Fig. 5.4/5.6-style PNG of a closed-loop run (planned CoM/ZMP, measured CoM dashed)."""
    log = result.log
    if len(log.get("t", ())) == 0:
        return
    plot_gait(path, log["t"], log["com"], log["zmp"], log["left_foot"], log["right_foot"],
              log["support"], measured_com=log["com_measured"],
              title=f"{result.scenario} (closed loop{', FELL' if result.fell else ''})")


def main(argv: list[str] | None = None) -> int:
    """Run one scenario's footsteps in closed loop, or sweep step lengths up a riser."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", help="scenario TOML with [[footstep]] entries")
    parser.add_argument("--out", help="folder for closed_loop.png and summary.json")
    parser.add_argument("--sweep-riser", type=float, metavar="H",
                        help="instead: find the longest step-to up a full-width riser of H m")
    parser.add_argument("--sweep-primitives", action="store_true",
                        help="instead: walk every catalogue primitive (flat and risers)")
    parser.add_argument("--riser", type=float, action="append", metavar="H",
                        help="risers [m] for --sweep-primitives (repeatable; default 0, "
                             "0.02, 0.04; 0 = flat)")
    parser.add_argument("--x", help="comma-separated forward offsets [m] for "
                                    "--sweep-primitives (default all)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        dest="overrides", help="controller setting for --sweep-primitives "
                                               "(e.g. kinematics.knee_min=-0.1; repeatable)")
    parser.add_argument("--steps", default="0.17,0.18,0.19,0.20,0.21,0.22,0.23",
                        help="step lengths [m] for --sweep-riser")
    args = parser.parse_args(argv)
    if args.sweep_primitives:
        risers = tuple(args.riser) if args.riser else (0.0, 0.02, 0.04)
        xs = tuple(float(v) for v in args.x.split(",")) if args.x else PRIMITIVE_X
        rows = primitive_sweep(risers, xs, params=simulated_nao_params(tuple(args.overrides)))
        print(_table(rows))
        print(json.dumps({"runs": len(rows), "passing": sum(bool(r["passes"]) for r in rows),
                          "falls": sum(bool(r["fell"]) for r in rows)}))
        return 0
    if args.sweep_riser is not None:
        rows = step_up_sweep(args.sweep_riser, [float(v) for v in args.steps.split(",")])
        for row in rows:
            print(json.dumps(row))
        print(json.dumps({
            "riser_m": args.sweep_riser,
            "longest_step_without_fall_m": max(
                (r["step_m"] for r in rows if not r["fell"]), default=None),  # type: ignore[type-var]
            "longest_step_passing_m": max(
                (r["step_m"] for r in rows if r["passes_gait_criteria"]), default=None),  # type: ignore[type-var]
        }))
        return 0
    if not args.scenario or not args.out:
        parser.error("--scenario and --out are required (or use --sweep-riser)")
    scenario = load_scenario(args.scenario)
    os.makedirs(args.out, exist_ok=True)
    result = run_closed_loop(scenario)
    write_plot(result, os.path.join(args.out, "closed_loop.png"))
    with open(os.path.join(args.out, "summary.json"), "w", encoding="utf-8") as handle:
        json.dump(result.summary(), handle, indent=2)
    print(json.dumps(result.summary()))
    return 0 if passed(result) else 1


if __name__ == "__main__":
    sys.exit(main())
