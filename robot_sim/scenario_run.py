"""``stairs sim run``: the whole stack on one scenario, over the bus, judged.

Starts the simulator (lockstep clock), the gait daemon, the planning daemon and
the Rerun bridge as separate processes on a private loopback mesh, sends the
scenario's goal as a client would, follows the execution to its end and writes
``DIR/summary.json`` and ``DIR/run.rrd``.

The judge's figures (fall, torso tilt, where each foot really landed) come
from the simulator's ground truth, which the simulator writes at exit
(``--judge-out``, read back by :func:`robot_sim.judge.read_judge_file`); none
of it reaches the daemons. A scenario with a ``[[footstep]]`` list is sent as
a plan (:mod:`robot_sim.handwritten_plan`); the landings are paired with the
steps walked (:mod:`robot_sim.walked_plans`, :mod:`robot_sim.landing_match`).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from protocol import (
    CONTROL_PERIOD_S,
    ExecutionState,
    ExecutionStatus,
    FootstepPlan,
    GaitState,
    Goal,
    GoalReply,
    Keys,
    PlanAck,
)
from protocol.errors import ConfigError
from protocol.mapfile import save_map
from protocol.scenario import Scenario, load_scenario
from robot_sim.handwritten_plan import handwritten_plan
from robot_sim.judge import read_judge_file
from robot_sim.landing_match import footstep_errors
from robot_sim.walked_plans import WalkRecorder, judge_walk
from runtime.bus import Bus
from runtime.client import TERMINAL_STATES, send_goal
from runtime.launch import DaemonSpec, LaunchError, Stack
from runtime.service import BusConfig, open_session

CONFIG_DIR = Path(__file__).resolve().parents[1] / "config"
LOCKSTEP_STATE_TIMEOUT_S = 5.0  # [s] wall time without a RobotState before the gait stops
# [s] every daemon READY: the planner compiles its kernels first, 18 s from numba's disk
# cache and 60-105 s cold at load 8-16 (a checkout whose kernel sources just changed)
READY_TIMEOUT_S = 180.0
# [m] the plan ends with the feet midpoint inside the goal circle (thesis Algorithm 1);
# the executed stance may differ by the gait's landing tolerance (1 cm per foot).
GOAL_TOLERANCE = 0.01


@dataclass
class RunOptions:
    """How to run one scenario."""

    scenario: str
    out: str
    headless: bool = True
    timeout_s: float = 600.0  # [s] wall time for the whole run
    settle_s: float = 1.0  # [s] sim time standing before the goal is sent
    extra: tuple[str, ...] = ()  # "DAEMON.KEY=VALUE": --set KEY=VALUE for that daemon
    camera: bool | None = None  # depth camera on; None: only where the map comes from depth


DAEMONS = ("sim", "gait", "planner", "viz")


def daemon_overrides(settings: tuple[str, ...]) -> dict[str, list[str]]:
    """Route ``DAEMON.KEY=VALUE`` settings to ``--set KEY=VALUE`` of that daemon.

    Raises:
        ConfigError: A setting that names no daemon.
    """
    out: dict[str, list[str]] = {name: [] for name in DAEMONS}
    for setting in settings:
        daemon, _, rest = setting.partition(".")
        if daemon not in out or "=" not in rest:
            raise ConfigError(f"expected DAEMON.KEY=VALUE with DAEMON one of {list(DAEMONS)}, "
                              f"got {setting!r}", source="--set")
        out[daemon] += ["--set", rest]
    return out


def daemon_specs(scenario: Scenario, options: RunOptions, out: Path) -> list[DaemonSpec]:
    """The four processes of a run and their settings."""
    start = scenario.start_midpoint()
    start_text = "[" + ", ".join(f"{v:.6f}" for v in start) + "]"
    planner_sets = ["--set", "min_frames=10"]
    if scenario.map_source == "ground-truth":
        map_path = out / "ground_truth_map.npz"
        save_map(map_path, scenario.rasterise())
        planner_sets = ["--set", "map_source=file", "--set", f"map_file={map_path}",
                        "--set", "planner.feasibility.flatness_tolerance=0.0",
                        "--set", "planner.feasibility.footprint_margin=0.0"]
    sim = ["sim", "serve", "--scenario", options.scenario, "--clock", "lockstep",
           "--judge-out", str(out / "judge.json")]
    camera = options.camera if options.camera is not None else scenario.map_source == "depth"
    if not camera:
        sim += ["--set", "camera.enabled=false"]  # rendering is most of a lockstep tick
    if not options.headless:
        sim.append("--gui")
    extra = daemon_overrides(options.extra)
    return [
        DaemonSpec("sim", [*sim, *extra["sim"]]),
        # lockstep: robot time stands still while the host is busy, so a wall-time gap in
        # the RobotStates is no fault of the robot (a loaded 2-core host stalled the
        # simulator 0.5 s and the gait stopped mid-walk); a real robot keeps 0.5 s
        DaemonSpec("gait", ["daemon", "gait", "--config", str(CONFIG_DIR / "gait.toml"),
                            "--set", f"start={start_text}",
                            "--set", f"state_timeout_s={LOCKSTEP_STATE_TIMEOUT_S}",
                            *extra["gait"]]),
        DaemonSpec("planner", ["daemon", "planner", "--config",
                               str(CONFIG_DIR / "planner.toml"), *planner_sets,
                               *extra["planner"]]),
        DaemonSpec("viz", ["daemon", "viz", "--config", str(CONFIG_DIR / "viz.toml"),
                           "--set", f"recording={out / 'run.rrd'}", *extra["viz"]]),
    ]


RESEND_S = 0.5  # [s] a plan is sent again after this long without an answer
REFUSAL_GRACE_S = 1.0  # [s] after a refusal, how long an acceptance of a later copy may take


def send_plan(bus: Bus, keys: Keys, plan: FootstepPlan, plans: list[FootstepPlan],
              timeout_s: float = 5.0) -> GoalReply:
    """Send a hand-written plan straight to the gait (SPEC 6.2) and await its PlanAck.

    The plan is sent again every :data:`RESEND_S` until the gait answers (the
    first sample may go out before the gait's subscription is matched). The
    copies are one plan, so the gait's answers to them are one answer: any
    acceptance is the answer. A refusal may be the gait's queue dropping an
    older copy for a newer one (a loaded host: two copies queued before the
    first was validated); sending then stops, and the refusal stands only if
    no acceptance follows within :data:`REFUSAL_GRACE_S`.
    """
    acks: list[PlanAck] = []
    bus.subscribe(keys.plan_ack, PlanAck, lambda _e, ack: acks.append(ack))
    publisher = bus.publisher(keys.plan, FootstepPlan)
    deadline = time.monotonic() + timeout_s
    next_send = time.monotonic()
    refused_at: float | None = None
    while time.monotonic() < deadline:
        mine = [a for a in acks if a.plan_id == plan.plan_id]
        if any(a.accepted for a in mine):
            plans.append(plan)
            return GoalReply(goal_id="run", accepted=True, plan_id=plan.plan_id,
                             steps=len(plan.footsteps))
        now = time.monotonic()
        if mine and refused_at is None:
            refused_at = now
        if refused_at is not None and now - refused_at > REFUSAL_GRACE_S:
            return GoalReply(goal_id="run", accepted=False, reason=mine[-1].reason,
                             plan_id=plan.plan_id, steps=len(plan.footsteps))
        if refused_at is None and now >= next_send:
            publisher.put(plan)
            next_send = now + RESEND_S
        time.sleep(0.05)
    refusals = [a for a in acks if a.plan_id == plan.plan_id]
    return GoalReply(goal_id="run", accepted=False, plan_id=plan.plan_id,
                     reason=refusals[-1].reason if refusals else "the robot did not acknowledge")


def run_scenario(options: RunOptions) -> dict[str, Any]:
    """Run the stack on one scenario; return (and write) the summary."""
    scenario = load_scenario(options.scenario)
    out = Path(options.out)
    out.mkdir(parents=True, exist_ok=True)
    wall0 = time.monotonic()
    specs = daemon_specs(scenario, options, out)
    stack = Stack(specs, out / "logs")
    summary: dict[str, Any] = {"scenario": scenario.name, "reached_goal": False,
                               "fell": False, "steps_planned": 0, "steps_executed": 0,
                               "max_torso_tilt_deg": 0.0, "max_footstep_error_m": 0.0,
                               "sim_time_s": 0.0, "wall_time_s": 0.0, "plan_status": "",
                               "reason": ""}
    walk = WalkRecorder()  # the plans heard and the gait's progress through them
    final_state: ExecutionStatus | None = None
    try:
        stack.start(timeout_s=READY_TIMEOUT_S)
        keys = Keys(robot="nao")
        session = open_session(BusConfig(connect=tuple(s.endpoint for s in specs)))
        try:
            bus = Bus(session, keys, "run")
            gait = bus.latest(keys.gait_state, GaitState)
            statuses = bus.latest(keys.execution_status, ExecutionStatus)
            bus.subscribe(keys.plan, FootstepPlan, walk.on_plan)
            bus.subscribe(keys.gait_state, GaitState, walk.on_gait)
            deadline = wall0 + options.timeout_s
            while (gait.get() is None  # the robot's own clock: ticks of the control period
                   or gait.get().tick * CONTROL_PERIOD_S < options.settle_s):  # type: ignore[union-attr]
                stack.check_alive()
                if time.monotonic() > deadline:
                    raise LaunchError("gait", "no GaitState from the standing robot")
                time.sleep(0.05)
            reply: GoalReply | None
            if scenario.footsteps:
                reply = send_plan(bus, keys, handwritten_plan(
                    scenario, gait.get().left_foot, gait.get().right_foot),  # type: ignore[union-attr]
                    walk.plans)
            else:
                gx, gy = scenario.goal_position
                reply = send_goal(
                    session, keys, Goal(goal_id="run", x=gx, y=gy, radius=scenario.goal_radius),
                    timeout_s=max(1.0, deadline - time.monotonic()))
            if reply is None:
                summary["reason"] = "no answer from the planner"
            elif not reply.accepted:
                summary["plan_status"] = "failed"
                summary["reason"] = reply.reason
            else:
                summary["plan_status"] = "ok"
                summary["planning_time_ms"] = round(reply.planning_time_ms, 1)
                summary["tree_size"] = reply.tree_size
                while time.monotonic() < deadline:
                    stack.check_alive()
                    status = statuses.get()
                    # a replanned walk ends under a later plan of the same goal
                    ours = {p.plan_id for p in walk.plans if p.goal_id == reply.goal_id
                            and reply.goal_id} | {reply.plan_id}
                    if (status is not None and status.plan_id in ours
                            and status.state in TERMINAL_STATES):
                        # a walk done in stages stops where a stage ends when no replan
                        # joined it in time: the planner's next stage follows soon
                        if status.state != ExecutionState.DONE or _at_goal(
                                gait.get(), scenario) or not _next_plan_comes(
                                walk.plans, ours, statuses, status, deadline):
                            final_state = status
                            break
                    time.sleep(0.05)
                else:
                    summary["reason"] = "execution did not end in time"
        finally:
            session.close()
    except LaunchError as exc:
        summary["reason"] = str(exc)
    finally:
        stack.stop()
    walked = judge_walk(walk.plans, walk.progress, out)
    plans_walked = walked.plans_walked
    judge = read_judge_file(out / "judge.json")
    executed, error, yaw_error = footstep_errors(walked.judged, judge.get("landings", []))
    planned = walked.steps_planned
    final = judge.get("final_midpoint")
    goal_distance = (math.dist(final[:2], scenario.goal_position) if final is not None
                     else math.inf)
    reached = goal_distance <= scenario.goal_radius + GOAL_TOLERANCE
    summary.update({
        "reached_goal": reached and not judge.get("fell", False),
        "fell": bool(judge.get("fell", False)),
        "fall_reason": judge.get("fall_reason", ""),
        "steps_planned": planned,
        "plans_walked": plans_walked,
        "replans": max(0, plans_walked - 1),
        "steps_executed": executed,
        "max_torso_tilt_deg": round(float(judge.get("max_torso_tilt_deg", 0.0)), 3),
        "max_footstep_error_m": round(error, 5),
        "max_footstep_yaw_error_deg": round(yaw_error, 3),
        "sim_time_s": round(float(judge.get("sim_time_s", 0.0)), 3),
        "wall_time_s": round(time.monotonic() - wall0, 3),
        "execution": str(final_state.state) if final_state is not None else "",
        "final_midpoint": final,
        "goal_distance_m": round(goal_distance, 4) if final is not None else None,
        # a box moved during the run (--move-box, MoveBox): did the robot touch it?
        "moved_boxes": judge.get("moved_boxes", []),
        "touched_moved_box": bool(judge.get("moved_box_contacts")),
        "moved_box_contacts": judge.get("moved_box_contacts", []),
    })
    if final_state is not None and final_state.state != ExecutionState.DONE:
        summary["reason"] = summary["reason"] or final_state.detail
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


STAGE_GRACE_S = 20.0  # [s] wall time a finished stage waits for the planner's next stage


def _at_goal(state: GaitState | None, scenario: Scenario) -> bool:
    """Whether the gait's feet stand in the goal circle (its own belief, no ground truth)."""
    if state is None:
        return False
    mid = 0.5 * (np.asarray(state.left_foot[:2]) + np.asarray(state.right_foot[:2]))
    return math.dist(mid.tolist(), scenario.goal_position) <= scenario.goal_radius


def _next_plan_comes(plans: list[FootstepPlan], ours: set[str], statuses: Any,
                     done: ExecutionStatus, deadline: float) -> bool:
    """After a stage ended short of the goal: wait for the next plan of the goal to run."""
    seen = len(plans)
    until = min(deadline, time.monotonic() + STAGE_GRACE_S)
    while time.monotonic() < until:
        status = statuses.get()
        if status is not None and status.plan_id != done.plan_id and \
                status.plan_id in ({p.plan_id for p in plans[seen:]} | ours) and \
                status.state == ExecutionState.EXECUTING:
            return True
        time.sleep(0.05)
    return False


__all__ = [
    "DAEMONS",
    "GOAL_TOLERANCE",
    "READY_TIMEOUT_S",
    "RunOptions",
    "daemon_overrides",
    "daemon_specs",
    "run_scenario",
    "send_plan",
]
