"""The robustness benchmark's runs: one ``stairs sim run`` (lockstep) or a live stack and goal.

Each run is a process tree of its own bounded by a timeout: SIGINT first (the
run stops its daemons), SIGKILL to whatever is left after a grace. The live
run starts the daemons from their shipped configs as a user starts them
(``runtime.launch``) and judges the landings against the plan heard on the bus
as ``stairs sim run`` does.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]  # bench/support/ -> the checkout
sys.path.insert(0, str(ROOT))  # the project packages

from protocol import FootstepPlan, GaitState, Heartbeat, Keys  # noqa: E402
from protocol.scenario import load_scenario  # noqa: E402
from robot_sim.landing_match import footstep_errors  # noqa: E402
from robot_sim.scenario_run import GOAL_TOLERANCE, daemon_overrides  # noqa: E402
from robot_sim.walked_plans import judge_walk  # noqa: E402
from runtime.bus import Bus  # noqa: E402
from runtime.launch import DaemonSpec, LaunchError, Stack  # noqa: E402
from runtime.service import BusConfig, open_session  # noqa: E402

from .robustness_verdict import Run, judge, read_json  # noqa: E402

CONFIG = ROOT / "config"
STOP_GRACE_S = 30.0  # [s] after SIGINT, before the process tree is killed
SETTLE_S = 1.0  # [s] robot time standing before the live goal (as `stairs sim run`)


def stairs_command() -> list[str]:
    """The ``stairs`` console script of this interpreter (or the module behind it)."""
    script = Path(sys.executable).with_name("stairs")
    return [str(script)] if script.exists() else [sys.executable, "-m", "runtime.cli"]


def _descendants(pid: int) -> list[int]:
    """Process ids below ``pid`` (from /proc), deepest last."""
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as handle:
                ppid = int(handle.read().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        children.setdefault(ppid, []).append(int(entry))
    out, todo = [], [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            out.append(child)
            todo.append(child)
    return out


def _stop_tree(proc: subprocess.Popen[bytes]) -> None:
    """SIGINT (the run stops its daemons), then SIGKILL whatever is left, by process id."""
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=STOP_GRACE_S)
        return
    except subprocess.TimeoutExpired:
        pass
    for pid in [*_descendants(proc.pid), proc.pid]:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    proc.wait()


def run_lockstep(run: Run, timeout_s: float, keep_recording: bool) -> Run:
    """``stairs sim run`` on the run's scenario, bounded by ``timeout_s`` (+ a grace)."""
    args = ["sim", "run", "--scenario", str(run.scenario), "--headless", "--out",
            str(run.directory), "--timeout", f"{timeout_s:g}"]
    for setting in run.extra:
        args += ["--set", setting]
    replay = [*args[:5], str(run.directory / "replay"), *args[6:]]
    run.replay = "stairs " + " ".join(replay)
    with open(run.directory / "run.log", "wb") as log:
        proc = subprocess.Popen([*stairs_command(), *args], stdout=log,
                                stderr=subprocess.STDOUT, cwd=ROOT)
        try:
            proc.wait(timeout=timeout_s + 90.0)  # the run's own limit, then stopping it
        except subprocess.TimeoutExpired:
            run.timed_out = True
            _stop_tree(proc)
    judge(run, keep_recording)
    return run


def run_live(run: Run, timeout_s: float, keep_recording: bool) -> Run:
    """The default scenario with the daemons from their shipped configs, live clock."""
    scenario = load_scenario(run.scenario)
    overrides = daemon_overrides(run.extra)
    judge_path = run.directory / "judge.json"
    specs = [
        DaemonSpec("sim", ["sim", "serve", "--config", str(CONFIG / "sim.toml"), "--judge-out",
                           str(judge_path), *overrides["sim"]]),
        DaemonSpec("gait", ["daemon", "gait", "--config", str(CONFIG / "gait.toml"),
                            *overrides["gait"]]),
        DaemonSpec("planner", ["daemon", "planner", "--config", str(CONFIG / "planner.toml"),
                               *overrides["planner"]]),
    ]
    connect = [a for s in specs for a in ("--connect", s.endpoint)]
    gx, gy = scenario.goal_position
    goal_args = ["goal", f"{gx:g}", f"{gy:g}", "--radius", f"{scenario.goal_radius:g}",
                 *connect, "--timeout", f"{timeout_s:g}", "--plan-timeout", "120"]
    run.replay = ("stairs sim serve --config config/sim.toml & stairs daemon gait --config "
                  "config/gait.toml & stairs daemon planner --config config/planner.toml & "
                  f"stairs goal {gx:g} {gy:g}")
    summary: dict[str, Any] = {"scenario": scenario.name, "clock": "live", "reached_goal": False,
                               "fell": False, "steps_planned": 0, "steps_executed": 0,
                               "plan_status": "", "reason": ""}
    plans: list[FootstepPlan] = []
    progress: list[tuple[str, int]] = []  # the gait's (plan_id, step_index) as it changed
    heartbeats: dict[str, dict[str, int]] = {}
    wall0 = time.monotonic()
    stack = Stack(specs, run.directory / "logs")
    goal_code: int | None = None
    try:
        stack.start(timeout_s=180.0)
        session = open_session(BusConfig(connect=tuple(s.endpoint for s in specs)))
        try:
            keys = Keys(robot="nao")
            bus = Bus(session, keys, "bench")
            gait = bus.latest(keys.gait_state, GaitState)
            bus.subscribe(keys.plan, FootstepPlan, lambda _e, p: plans.append(p))

            def on_gait(_envelope: Any, state: GaitState) -> None:
                here = (state.plan_id, state.step_index)
                if state.plan_id and (not progress or progress[-1] != here):
                    progress.append(here)

            bus.subscribe(keys.gait_state, GaitState, on_gait)
            bus.subscribe(keys.heartbeats, Heartbeat,
                          lambda _e, hb: heartbeats.__setitem__(hb.sender, dict(hb.counters)))
            deadline = time.monotonic() + 120.0
            while gait.get() is None or gait.get().tick * 0.01 < SETTLE_S:  # type: ignore[union-attr]
                stack.check_alive()
                if time.monotonic() > deadline:
                    raise LaunchError("gait", "no GaitState from the standing robot")
                time.sleep(0.05)
            with open(run.directory / "goal.log", "w") as log:
                goal = subprocess.run([*stairs_command(), *goal_args], stdout=log,
                                      stderr=subprocess.STDOUT, cwd=ROOT,
                                      timeout=timeout_s + 150.0)
            goal_code = goal.returncode
            time.sleep(0.5)  # the last landing settles (the referee reads it 0.1 s after)
            stack.check_alive()
        finally:
            session.close()
    except LaunchError as exc:
        summary["reason"] = str(exc)
    except subprocess.TimeoutExpired:
        run.timed_out = True
        summary["reason"] = "stairs goal did not end in time"
    finally:
        stack.stop(grace_s=10.0)  # the sim writes judge.json as it stops
    goal_log = (run.directory / "goal.log").read_text() if (
        run.directory / "goal.log").exists() else ""
    # as `stairs sim run` judges: each landing against the plan executing when it landed
    walk = judge_walk(plans, progress, run.directory)
    plan, plans_walked, steps_planned = walk.plan, walk.plans_walked, walk.steps_planned
    judged = read_json(judge_path)
    executed, error, yaw_error = footstep_errors(walk.judged, judged.get("landings", []))
    final = judged.get("final_midpoint")
    distance = math.dist(final[:2], scenario.goal_position) if final is not None else math.inf
    if goal_code == 3:
        summary["plan_status"] = "failed"
        summary["reason"] = summary["reason"] or goal_log.strip().splitlines()[-1]
    elif plan is not None:
        summary["plan_status"] = "ok"
    elif goal_code is not None:
        summary["reason"] = summary["reason"] or f"stairs goal exited {goal_code}: " + (
            goal_log.strip().splitlines() or [""])[-1]
    if "no end of execution" in goal_log:  # stairs goal gave up following (exit 5)
        summary["reason"] = "execution did not end in time (stairs goal --timeout)"
    summary.update({
        "reached_goal": bool(distance <= scenario.goal_radius + GOAL_TOLERANCE
                             and not judged.get("fell", False)),
        "fell": bool(judged.get("fell", False)),
        "fall_reason": judged.get("fall_reason", ""),
        "steps_planned": steps_planned,
        "steps_executed": executed,
        "plans_walked": plans_walked,
        "replans": max(0, plans_walked - 1),
        "max_torso_tilt_deg": round(float(judged.get("max_torso_tilt_deg", 0.0)), 3),
        "max_footstep_error_m": round(error, 5),
        "max_footstep_yaw_error_deg": round(yaw_error, 3),
        "sim_time_s": round(float(judged.get("sim_time_s", 0.0)), 3),
        "wall_time_s": round(time.monotonic() - wall0, 3),
        "goal_exit_code": goal_code,
        "final_midpoint": final,
        "goal_distance_m": round(distance, 4) if final is not None else None,
        "counters": heartbeats,
    })
    if not judged:
        summary["reason"] = summary["reason"] or "no referee findings (judge.json)"
    (run.directory / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    judge(run, keep_recording)
    return run
