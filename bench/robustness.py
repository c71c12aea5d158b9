"""Benchmark: does the robot walk every plan? Generated worlds, the thesis' scenarios, live clock.

Three sets of runs, each a separate process tree bounded by a timeout, with the
shipped configs (config/*.toml) unless ``--set`` says otherwise:

1. ``generated``: one World of Stairs scenario per seed of ``--seeds A:B``
   (default 1000:1050, 50 runs), family ``FAMILIES[seed % 4]`` (stairs up, up
   and down, platforms to walk round, boxes on steps; ``robot_sim.scenario_gen``),
   each through ``stairs sim run --scenario F --headless --out DIR`` (lockstep).
   Seeds 0-99 are for development; the figures are reported on 1000 and up, so
   nothing is tuned to the scenarios it is judged on.
2. ``thesis``: every thesis scenario in config/scenarios (description "Thesis
   Ch. ...") with planner seeds 0, 1, 2 (``--set planner.seed=S``, and the
   camera's noise seed where the map comes from depth). Hand-written footsteps
   (Ch. 5.2-5.3) do not use the planner: their three runs repeat one plan.
3. ``live``: the default scenario (config/scenarios/stair-climbing-unknown.toml)
   with the daemons started as a user starts them (``stairs sim serve --config
   config/sim.toml``, ``stairs daemon gait --config config/gait.toml``,
   ``stairs daemon planner --config config/planner.toml``; live clock, camera
   on), on their own loopback ports (``runtime.launch``), then ``stairs goal X
   Y``. The simulator's referee writes its ground-truth findings at exit
   (``--judge-out``); the landings are compared with the plan heard on the bus
   as ``stairs sim run`` does (``runtime.stack``). Live runs go one at a time,
   after the others: load is what the live clock is sensitive to.

A run succeeds when the robot reached the goal, did not fall, executed every
planned step, and every landing was within 1 cm of its plan (the judge's
figures in summary.json). A failed run counts once, under the first kind that
applies: error (the stack did not start or died), timeout, planner_failed,
fell, step_unexecuted, landing_off, missed_goal.

Every run keeps its directory under ``--out`` (default out/robustness):
scenario.toml, summary.json, plan.json, judge.json, logs/, result.json (what
this benchmark made of it, and the command that replays it); run.rrd only for
failed runs (``--keep-recordings`` keeps all). ``runs.json`` lists every run
and ``figures.json`` holds the last line.

Figures: ``success_rate`` and ``fall_rate`` over the generated runs,
``thesis_success_rate``, ``live_success_rate``; ``median_landing_error_m``
over every landing matched to its planned step (k-th planned step of a foot
with that foot's k-th landing); ``mean_step_time_s``: mean time between
consecutive landings, also for runs whose plan stays on one level
(``mean_step_time_flat_s``) and runs whose plan changes height
(``mean_step_time_stairs_s``).

``--quick``: seeds 1000:1008 (two per family), thesis scenarios with planner
seed 0 only, one live run.

Usage: python bench/robustness.py [--quick] [--seeds A:B] [--jobs N] [--out DIR]
       [--set DAEMON.KEY=VALUE ...] [--timeout S] [--live-runs N] [--sets generated,thesis,live]
       [--map ground-truth|depth] [--keep-recordings]
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import shutil
import signal
import statistics
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from protocol import FootstepPlan, GaitState, Heartbeat, Keys
from protocol.errors import InputError
from protocol.scenario import load_scenario
from robot_sim.commands.scenario import (
    check_capability,
    check_config,
    generate_scenario,
    write_generated,
)
from robot_sim.landing_match import footstep_errors, match_landings
from robot_sim.scenario_run import GOAL_TOLERANCE, daemon_overrides
from robot_sim.walked_plans import judge_walk
from runtime.bus import Bus
from runtime.launch import DaemonSpec, LaunchError, Stack
from runtime.service import BusConfig, open_session

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config"
DEFAULT_SCENARIO = CONFIG / "scenarios" / "stair-climbing-unknown.toml"
FAMILIES = ("stairs-up", "stairs-up-down", "platforms", "mixed")
TILED = {"mixed": "mixed-tiled"}  # the same worlds without overlapping patches
THESIS_SEEDS = (0, 1, 2)
LANDING_TOLERANCE = 0.01  # [m] issue 9: every landing within 1 cm of its plan
LEVEL_CHANGE = 0.005  # [m] a plan with a step changing height by more is a stairs run
KINDS = ("error", "timeout", "planner_failed", "fell", "step_unexecuted", "landing_off",
         "missed_goal")
STOP_GRACE_S = 30.0  # [s] after SIGINT, before the process tree is killed
SETTLE_S = 1.0  # [s] robot time standing before the live goal (as `stairs sim run`)


def stairs_command() -> list[str]:
    """The ``stairs`` console script of this interpreter (or the module behind it)."""
    script = Path(sys.executable).with_name("stairs")
    return [str(script)] if script.exists() else [sys.executable, "-m", "runtime.cli"]


@dataclass
class Run:
    """One run: where it is, what it is, and what came of it."""

    set: str  # generated, thesis, live
    name: str
    directory: Path
    scenario: Path
    family: str
    seed: int | None = None
    extra: tuple[str, ...] = ()
    info: dict[str, Any] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)
    timed_out: bool = False
    ok: bool = False
    kind: str = ""
    kinds: list[str] = field(default_factory=list)
    landing_errors_m: list[float] = field(default_factory=list)
    step_times_s: list[float] = field(default_factory=list)
    stairs: bool = False
    replay: str = ""


# --- judging -------------------------------------------------------------------------------

def classify(summary: dict[str, Any], timed_out: bool) -> list[str]:
    """Every failure kind a run shows, in priority order (empty: success)."""
    kinds = []
    reason = str(summary.get("reason", ""))
    status = summary.get("plan_status")
    if timed_out or "did not end in time" in reason:
        kinds.append("timeout")
    elif not summary or status not in ("ok", "failed"):
        kinds.append("error")  # the stack did not start, a daemon died, nobody answered
    if status == "failed":
        kinds.append("planner_failed")
    if summary.get("fell"):
        kinds.append("fell")
    planned = int(summary.get("steps_planned", 0))
    if status == "ok" and int(summary.get("steps_executed", 0)) < planned:
        kinds.append("step_unexecuted")
    if float(summary.get("max_footstep_error_m", 0.0)) > LANDING_TOLERANCE:
        kinds.append("landing_off")
    if not summary.get("reached_goal"):
        kinds.append("missed_goal")
    return [k for k in KINDS if k in kinds]


def landing_details(plan_doc: dict[str, Any] | None, landings: list[dict[str, Any]],
                    ) -> tuple[list[float], list[float]]:
    """Landing error [m] of each matched step, and the times [s] between those landings.

    Matching as ``runtime.stack.footstep_errors`` (``runtime.stack.match_landings``).
    """
    if not plan_doc:
        return [], []
    steps = [(str(s["side"]), float(s["x"]), float(s["y"]), float(s["z"]), float(s["yaw"]))
             for s in plan_doc.get("footsteps", [])]
    start = {side: tuple(float(plan_doc["start"][side][k]) for k in ("x", "y", "z", "yaw"))
             for side in ("left", "right")}
    matched = match_landings(start, steps, landings).landings
    errors = [math.dist(step[1:4], (got["x"], got["y"], got["z"]))
              for step, got in zip(steps, matched, strict=False)]
    times = [float(got["t"]) for got in matched]
    return errors, [b - a for a, b in itertools.pairwise(times)]


def plan_climbs(plan_doc: dict[str, Any] | None) -> bool:
    """Whether any step of the plan changes its foot's height by more than LEVEL_CHANGE."""
    if not plan_doc:
        return False
    last_z = {side: float(plan_doc["start"][side]["z"]) for side in ("left", "right")}
    for step in plan_doc.get("footsteps", []):
        if abs(float(step["z"]) - last_z[str(step["side"])]) > LEVEL_CHANGE:
            return True
        last_z[str(step["side"])] = float(step["z"])
    return False


def _progress(done: int, total: int, run: Run) -> None:
    """One line per finished run."""
    s = run.summary
    print(f"[{done}/{total}] {run.set:9s} {run.name:32s} "
          f"{'ok' if run.ok else run.kind:15s} steps {s.get('steps_executed', 0)}/"
          f"{s.get('steps_planned', 0)} wall {float(s.get('wall_time_s', 0)):.0f} s",
          flush=True)


def _read_json(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def judge(run: Run, keep_recording: bool) -> None:
    """Fill in the verdict of a finished run and write its result.json."""
    run.summary = _read_json(run.directory / "summary.json")
    run.kinds = classify(run.summary, run.timed_out)
    run.ok = not run.kinds
    run.kind = run.kinds[0] if run.kinds else ""
    # a replanned walk: each landing against the plan executing when it landed (the stack
    # writes those steps to executed_plan.json; plan.json is the last plan alone)
    plan_doc = (_read_json(run.directory / "executed_plan.json")
                or _read_json(run.directory / "plan.json") or None)
    landings = _read_json(run.directory / "judge.json").get("landings", [])
    run.landing_errors_m, run.step_times_s = landing_details(plan_doc, landings)
    run.stairs = plan_climbs(plan_doc)
    result = {"set": run.set, "name": run.name, "family": run.family, "seed": run.seed,
              "ok": run.ok, "kind": run.kind, "kinds": run.kinds, "timed_out": run.timed_out,
              "stairs": run.stairs, "info": run.info, "extra": list(run.extra),
              "landing_errors_m": [round(e, 5) for e in run.landing_errors_m],
              "step_times_s": [round(t, 3) for t in run.step_times_s],
              "summary": run.summary, "replay": run.replay}
    (run.directory / "result.json").write_text(json.dumps(result, indent=1) + "\n")
    recording = run.directory / "run.rrd"
    if run.ok and not keep_recording and recording.exists():
        recording.unlink()


# --- running -------------------------------------------------------------------------------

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


def _reset(directory: Path) -> None:
    if directory.exists():
        shutil.rmtree(directory)
    directory.mkdir(parents=True)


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
    judged = _read_json(judge_path)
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


# --- the sets ------------------------------------------------------------------------------

def parse_seeds(text: str) -> range:
    """``A:B`` (B excluded) to a range of seeds >= 0."""
    try:
        a, b = (int(v) for v in text.split(":"))
    except ValueError:
        raise InputError(f"expected A:B with integers A < B, got {text!r}",
                         field="--seeds") from None
    if not 0 <= a < b:
        raise InputError(f"expected 0 <= A < B, got {text!r}", field="--seeds")
    return range(a, b)


def generated_runs(seeds: range, out: Path, extra: tuple[str, ...], map_source: str,
                   notes: list[str]) -> list[Run]:
    """Write the scenarios of ``seeds`` (family by seed) and the runs that walk them."""
    check = check_config()
    capability = check_capability()  # generated goals are reachable within it
    runs = []
    for seed in seeds:
        family = FAMILIES[seed % len(FAMILIES)]
        name = f"{family}-{seed}"
        directory = out / "generated" / name
        _reset(directory)
        scenario = directory / "scenario.toml"
        run = Run("generated", name, directory, scenario, family, seed, extra)
        try:
            generated = generate_scenario(family, seed, check, map_source, capability)
            if generated.scenario is None and family in TILED:
                note = (f"{family}: the scenario contract refuses overlapping patches "
                        f"({generated.info['refused']}); ran {TILED[family]}, the same worlds "
                        f"without overlaps")
                if not any(n.startswith(f"{family}:") for n in notes):
                    notes.append(note)
                generated = generate_scenario(TILED[family], seed, check, map_source,
                                              capability)
                run.info["written_as"] = TILED[family]
        except InputError as exc:
            run.summary = {"reason": f"generation failed: {exc}"}
            run.kinds, run.kind = ["error"], "error"
            (directory / "result.json").write_text(json.dumps(
                {"set": run.set, "name": name, "ok": False, "kind": "error",
                 "reason": run.summary["reason"]}) + "\n")
            runs.append(run)
            continue
        write_generated(scenario, generated, seed)
        run.info.update(generated.info)
        runs.append(run)
    return runs


def thesis_runs(seeds: tuple[int, ...], out: Path, extra: tuple[str, ...]) -> list[Run]:
    """Every thesis scenario of config/scenarios with each planner seed."""
    runs = []
    for path in sorted((CONFIG / "scenarios").glob("*.toml")):
        scenario = load_scenario(path)
        if not scenario.description.startswith("Thesis"):
            continue
        for seed in seeds:
            name = f"{scenario.name}-seed{seed}"
            directory = out / "thesis" / name
            _reset(directory)
            shutil.copy(path, directory / "scenario.toml")
            sets = [f"planner.seed={seed}", f"sim.camera.seed={seed}"]
            runs.append(Run("thesis", name, directory, directory / "scenario.toml",
                            scenario.name, seed, (*sets, *extra),
                            info={"handwritten": bool(scenario.footsteps),
                                  "map_source": scenario.map_source}))
    return runs


def live_runs(count: int, out: Path, extra: tuple[str, ...]) -> list[Run]:
    """``count`` live-clock runs of the default scenario."""
    runs = []
    for i in range(count):
        directory = out / "live" / f"live-{i}"
        _reset(directory)
        shutil.copy(DEFAULT_SCENARIO, directory / "scenario.toml")
        runs.append(Run("live", f"live-{i}", directory, DEFAULT_SCENARIO, "live", None, extra))
    return runs


def warm_up() -> float:
    """Compile the planner daemon's kernels into numba's disk cache before the first run.

    A cold cache makes the first planner miss ``stairs sim run``'s start-up
    limit on a loaded machine (measured: 73 s of compilation at load 5).
    """
    from runtime.config import load_config
    from runtime.daemons.planner import PlannerDaemon, PlannerDaemonConfig

    started = time.monotonic()
    config = load_config(PlannerDaemonConfig, str(CONFIG / "planner.toml"), [])
    PlannerDaemon(config, base_dir=str(CONFIG), session_factory=None).warm_up()
    return time.monotonic() - started


# --- figures -------------------------------------------------------------------------------

def _rate(runs: list[Run], predicate: Any) -> float | None:
    return round(sum(1 for r in runs if predicate(r)) / len(runs), 4) if runs else None


def _mean(values: list[float]) -> float | None:
    return round(statistics.fmean(values), 4) if values else None


def figures(runs: list[Run], wall_s: float, notes: list[str]) -> dict[str, Any]:
    """The last-line JSON."""
    by_set = {name: [r for r in runs if r.set == name] for name in ("generated", "thesis",
                                                                     "live")}
    errors = [e for r in runs for e in r.landing_errors_m]
    flat = [t for r in runs if not r.stairs for t in r.step_times_s]
    stairs = [t for r in runs if r.stairs for t in r.step_times_s]
    failures = {kind: sum(1 for r in runs if r.kind == kind) for kind in KINDS}
    families = {}
    for family in FAMILIES:
        mine = [r for r in by_set["generated"] if r.family == family]
        if mine:
            families[family] = {"runs": len(mine), "success_rate": _rate(mine, lambda r: r.ok),
                                "fall_rate": _rate(mine, lambda r: "fell" in r.kinds)}
    out: dict[str, Any] = {
        "success_rate": _rate(by_set["generated"], lambda r: r.ok),
        "fall_rate": _rate(by_set["generated"], lambda r: "fell" in r.kinds),
        "thesis_success_rate": _rate(by_set["thesis"], lambda r: r.ok),
        "live_success_rate": _rate(by_set["live"], lambda r: r.ok),
        "overall_success_rate": _rate(runs, lambda r: r.ok),
        "overall_fall_rate": _rate(runs, lambda r: "fell" in r.kinds),
        "median_landing_error_m": round(statistics.median(errors), 5) if errors else None,
        "mean_step_time_s": _mean(flat + stairs),
        "mean_step_time_flat_s": _mean(flat),
        "mean_step_time_stairs_s": _mean(stairs),
        "runs": len(runs),
        "runs_generated": len(by_set["generated"]),
        "runs_thesis": len(by_set["thesis"]),
        "runs_live": len(by_set["live"]),
        "failures": failures,
        "families": families,
        "wall_time_s": round(wall_s, 1),
    }
    if notes:
        out["notes"] = notes
    return out


def _row(label: str, runs: list[Run]) -> str:
    n = len(runs)
    ok = sum(r.ok for r in runs)
    counts = [sum(1 for r in runs if r.kind == k) for k in KINDS]
    errors = [e for r in runs for e in r.landing_errors_m]
    times = [t for r in runs for t in r.step_times_s]
    median = f"{1e3 * statistics.median(errors):7.1f}" if errors else "      -"
    step = f"{statistics.fmean(times):6.2f}" if times else "     -"
    return (f"{label:22s} {n:4d} {ok:4d} " + " ".join(f"{c:5d}" for c in counts)
            + f" {median} {step}")


def print_table(runs: list[Run]) -> None:
    """Per family (and bearing), thesis and live: runs, successes, failures by kind."""
    head = " ".join(f"{k[:5]:>5s}" for k in KINDS)
    print(f"{'set / family':22s} {'runs':>4s} {'ok':>4s} {head} {'land mm':>7s} {'step s':>6s}")
    generated = [r for r in runs if r.set == "generated"]
    for family in FAMILIES:
        mine = [r for r in generated if r.family == family]
        if mine:
            print(_row(family, mine))
    for bearing in ("ahead", "beside", "behind"):
        mine = [r for r in generated if r.info.get("bearing") == bearing]
        if mine:
            print(_row(f"  goal {bearing}", mine))
    if generated:
        print(_row("generated", generated))
    thesis = [r for r in runs if r.set == "thesis"]
    for family in sorted({r.family for r in thesis}):
        print(_row(family, [r for r in thesis if r.family == family]))
    if thesis:
        print(_row("thesis", thesis))
    live = [r for r in runs if r.set == "live"]
    if live:
        print(_row("live", live))
    failed = [r for r in runs if not r.ok]
    if failed:
        print("failures (replay with the command in DIR/result.json):")
    for r in failed:
        s = r.summary
        print(f"  {r.set:9s} {r.name:32s} {r.kind:15s} steps {s.get('steps_executed', 0)}/"
              f"{s.get('steps_planned', 0)} land {1e3 * float(s.get('max_footstep_error_m', 0)):.1f}"
              f" mm {str(s.get('reason', '') or s.get('fall_reason', ''))[:70]}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true",
                        help="seeds 1000:1008, thesis planner seed 0, one live run")
    parser.add_argument("--seeds", default=None, help="generator seeds A:B (default 1000:1050)")
    parser.add_argument("--jobs", type=int, default=1, help="lockstep runs at once (default 1)")
    parser.add_argument("--out", default=str(ROOT / "out" / "robustness"),
                        help="directory of the per-run logs")
    parser.add_argument("--set", action="append", default=[], metavar="DAEMON.KEY=VALUE",
                        help="a setting of one daemon for every run, e.g. "
                             "planner.planner.catalogue.preset=default")
    parser.add_argument("--timeout", type=float, default=600.0,
                        help="wall-time limit of one run [s] (default 600)")
    parser.add_argument("--live-runs", type=int, default=None,
                        help="live-clock runs (default 5, 1 with --quick)")
    parser.add_argument("--map", dest="map_source", choices=("ground-truth", "depth"),
                        default="ground-truth", help="map source of the generated scenarios")
    parser.add_argument("--sets", default="generated,thesis,live",
                        help="which sets to run, comma-separated (default all three)")
    parser.add_argument("--keep-recordings", action="store_true",
                        help="keep run.rrd of successful runs too")
    args = parser.parse_args()
    try:
        seeds = parse_seeds(args.seeds or ("1000:1008" if args.quick else "1000:1050"))
        if args.jobs < 1:
            raise InputError(f"must be >= 1, got {args.jobs}", field="--jobs")
        if not (math.isfinite(args.timeout) and args.timeout > 0):
            raise InputError(f"must be positive, got {args.timeout}", field="--timeout")
        live_count = args.live_runs if args.live_runs is not None else (1 if args.quick else 5)
        if live_count < 0:
            raise InputError(f"must be >= 0, got {live_count}", field="--live-runs")
        extra = tuple(args.set)
        daemon_overrides(extra)
        sets = set(args.sets.split(","))
        if not sets or not sets <= {"generated", "thesis", "live"}:
            raise InputError(f"expected names out of generated,thesis,live, got {args.sets!r}",
                             field="--sets")
        if "live" not in sets:
            live_count = 0
    except InputError as exc:
        print(f"robustness: error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    wall0 = time.monotonic()
    print(f"warm-up: planner kernels compiled in {warm_up():.1f} s", flush=True)
    notes: list[str] = []
    runs = generated_runs(seeds, out, extra, args.map_source, notes) if "generated" in sets else []
    if "thesis" in sets:
        runs += thesis_runs(THESIS_SEEDS[:1] if args.quick else THESIS_SEEDS, out, extra)
    pending = [r for r in runs if not r.kinds]  # generation failures are judged already
    done = 0
    lock = threading.Lock()

    def walk(run: Run) -> Run:
        nonlocal done
        run_lockstep(run, args.timeout, args.keep_recordings)
        with lock:
            done += 1
            _progress(done, len(pending) + live_count, run)
        return run

    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        list(pool.map(walk, pending))
    for run in live_runs(live_count, out, extra):
        run_live(run, args.timeout, args.keep_recordings)
        runs.append(run)
        done += 1
        _progress(done, len(pending) + live_count, run)
    result = figures(runs, time.monotonic() - wall0, notes)
    (out / "figures.json").write_text(json.dumps(result, indent=1) + "\n")
    (out / "runs.json").write_text(json.dumps(
        [{"set": r.set, "name": r.name, "family": r.family, "seed": r.seed, "ok": r.ok,
          "kind": r.kind, "kinds": r.kinds, "directory": str(r.directory), "replay": r.replay}
         for r in runs], indent=1) + "\n")
    print_table(runs)
    for note in notes:
        print(f"note: {note}")
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
