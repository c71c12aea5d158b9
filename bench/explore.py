"""Benchmark: goals the robot cannot see from its start, reached by mapping and replanning.

Each explore scenario (``config/scenarios/explore-*.toml``: stairs beyond the
first view, a goal behind a platform too tall to step on, a goal 90 deg to the
side on a raised patch, stairs up and down farther out, a box that moves into
the way as the robot walks, by the script beside its scenario) runs through
``stairs sim run --scenario F --headless --out DIR`` (lockstep, the shipped
configs, the map from the simulated depth camera placed by the robot's own pose
estimate), one process tree at a time, bounded by ``--timeout``.

Per run: reached (the judge's ground truth: the final feet midpoint in the goal
circle, no fall), the plans the robot walked (the first one and each replan it
switched to at a step boundary), sim time to the goal, the largest landing error
against the plan executing when the foot landed, and, from the planner's log,
each accepted replan's latency: from the depth frame newest in the map the
replan was decided on (its arrival at the planner) to the gait's PlanAck of the
new plan, and where it went (``runtime.daemons.replan_timing.ReplanTiming``:
fusion, the wait for the trigger check at a landing, the check, the planning
map, safe zones, step checker, staging field, heuristic tables, search,
messages, the gait's validation and join), printed as a table of phases.

Last line JSON: ``success_rate``, ``replans_per_run``, ``time_to_goal_median_s``
(sim time, reached runs), ``replan_latency_p99_ms`` (frame -> PlanAck),
``replan_compute_p99_ms`` (the replan alone: decided -> PlanAck, the figure
before the frame was counted), ``replan_sent_p99_ms`` (frame -> plan sent, the
gait's join left out), ``replan_cpu_p99_ms`` (the planning thread's CPU time
from the check to the PlanAck: the figure load does not inflate),
``plan_switches`` (total), ``max_landing_error_m``, ``runs``.

``--quick``: the first two scenarios only. ``--compare``: each scenario also with
replans as before the replan budget and the tables' horizon (``BEFORE``), the
two in turns; their figures join the JSON as ``before_*``. ``--runs N``: each
scenario N times; explore-moving-box's runs after the first move the box by the
scripts of ``MOVE_BOX_VARIANTS`` in turn (earlier or later, slower or faster,
by time or by distance) instead of its ``.moves``. Each table notes the load
averages (the machine is shared).

The JSON also holds ``fall_rate`` and ``touched_box_runs`` (runs in which the
robot touched a box the simulator moved: the referee's ``touched_moved_box``).

Usage: python bench/explore.py [--quick] [--compare] [--runs N] [--out DIR] [--timeout S]
[--scenarios A,B]
"""

from __future__ import annotations

import argparse
import json
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ("explore-stairs-beyond-view", "explore-behind-platform", "explore-side-patch",
             "explore-stairs-up-down",
             "explore-moving-box")  # its box moves by the script beside it (.moves)
LATENCY = re.compile(r"replan \w+ after step \d+ .*latency (\d+) ms")
# the planner's breakdown of each accepted replan: "(replan N ms; phase ms, phase ms, ...)"
BREAKDOWN = re.compile(r"replan \w+ after step \d+ .*latency \d+ ms \(replan (\d+) ms"
                       r"(?:, cpu (\d+) ms)?; ([^)]*)\)")
PHASES = ("fuse", "wait", "check", "map", "zone", "checker", "field", "stager", "tables",
          "search", "progress", "message", "ack")


def stairs_command() -> list[str]:
    """The ``stairs`` console script of this interpreter (or the module behind it)."""
    script = Path(sys.executable).with_name("stairs")
    return [str(script)] if script.exists() else [sys.executable, "-m", "runtime.cli"]


# --runs: explore-moving-box's box scripts after its own .moves (stairs sim run --move-box):
# into the way nearer or farther, slower or faster, by distance or by robot time
# (not nearer than 0.9 m: "0.8m:0:1.0,0.05@0.5" slid the box into the robot's own foot)
MOVE_BOX_VARIANTS = ("0.9m:0:1.0,0.0@0.3", "1.2m:0:1.0,0.0@0.5", "6.0s:0:1.0,0.0@0.2",
                     "1.0m:0:1.0,-0.05@0.4", "1.1m:0:1.0,0.05@0.5")


def move_box_args(name: str, run: int) -> tuple[str, ...]:
    """The ``--move-box`` of run ``run`` of ``name`` (none: the scenario's own script)."""
    if name != "explore-moving-box" or run == 0:
        return ()
    return ("--move-box", MOVE_BOX_VARIANTS[(run - 1) % len(MOVE_BOX_VARIANTS)])


# --compare: replans as before the replan budget and the tables' horizon (the full
# [planner] budget, the whole map's tables)
BEFORE = ("planner.replan.budget=0", "planner.replan.lattice_horizon=0")


def run_one(name: str, out: Path, timeout_s: float, settings: tuple[str, ...] = (),
            extra: tuple[str, ...] = (), label: str = "") -> dict:
    """One scenario through ``stairs sim run``; its summary plus the replan latencies."""
    directory = out / (label or name)
    directory.mkdir(parents=True, exist_ok=True)
    args = [*stairs_command(), "sim", "run", "--scenario",
            str(ROOT / "config" / "scenarios" / f"{name}.toml"), "--headless", "--out",
            str(directory), "--timeout", f"{timeout_s:g}", *extra]
    for setting in settings:
        args += ["--set", setting]
    started = time.monotonic()
    with open(directory / "run.log", "wb") as log:
        proc = subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT, cwd=ROOT)
        try:
            proc.wait(timeout=timeout_s + 90.0)
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGINT)  # the run stops its daemons
            try:
                proc.wait(timeout=20.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
    try:
        summary = json.loads((directory / "summary.json").read_text())
    except (OSError, ValueError):
        summary = {"reached_goal": False, "reason": "no summary"}
    try:
        log_text = (directory / "logs" / "planner.log").read_text(errors="replace")
    except OSError:
        log_text = ""
    summary["replan_latencies_ms"] = [int(m) for m in LATENCY.findall(log_text)]
    summary["replan_breakdowns"] = [
        {"replan": float(total), **({"cpu": float(cpu)} if cpu else {}),
         **{name: float(ms) for name, ms in
            (part.rsplit(" ", 1) for part in phases.split(", ") if part)}}
        for total, cpu, phases in BREAKDOWN.findall(log_text)]
    summary["bench_wall_s"] = round(time.monotonic() - started, 1)
    summary["move_box"] = extra[1] if extra[:1] == ("--move-box",) else ""
    return summary


def report(results: dict[str, dict], label: str) -> dict:
    """Print the table and the latency breakdown of ``results``; their figures."""
    print(f"\n{label}: uptime {uptime()}")
    print(f"{'scenario':34s} {'reached':>7s} {'fell':>5s} {'box':>5s} {'plans':>5s} "
          f"{'sim s':>6s} {'err mm':>7s} {'replan ms (max)':>15s}  reason")
    latencies: list[int] = []
    for name, r in results.items():
        lat = r["replan_latencies_ms"]
        latencies += lat
        print(f"{name:34s} {bool(r.get('reached_goal'))!s:>7s} {bool(r.get('fell'))!s:>5s} "
              f"{bool(r.get('touched_moved_box'))!s:>5s} "
              f"{r.get('plans_walked', 0):>5d} {r.get('sim_time_s', 0.0):>6.1f} "
              f"{1e3 * r.get('max_footstep_error_m', 0.0):>7.1f} "
              f"{(max(lat) if lat else 0):>15d}  "
              f"{(r.get('move_box', '') + ' ' + str(r.get('reason', ''))).strip()[:60]}")
    breakdowns = [b for r in results.values() for b in r["replan_breakdowns"]]
    if breakdowns:
        print(f"where an accepted replan's latency goes ({len(breakdowns)} replans; ms, "
              "wall time): the depth frame newest in the map it was decided on -> PlanAck")
        print(f"{'phase':10s} {'median':>8s} {'p99':>8s} {'max':>8s}")
        for name in (*PHASES, "replan", "cpu"):
            values = [b.get(name, 0.0) for b in breakdowns]
            print(f"{name:10s} {np.median(values):8.0f} {np.percentile(values, 99):8.0f} "
                  f"{max(values):8.0f}")
    replan_ms = [b["replan"] for b in breakdowns]
    sent_ms = [sum(v for k, v in b.items() if k not in ("replan", "cpu", "ack"))
               for b in breakdowns]
    cpu_ms = [b["cpu"] for b in breakdowns if "cpu" in b]
    reached = [r for r in results.values() if r.get("reached_goal")]
    return {
        "success_rate": round(len(reached) / max(1, len(results)), 3),
        "fall_rate": round(sum(bool(r.get("fell")) for r in results.values())
                           / max(1, len(results)), 3),
        "touched_box_runs": sum(bool(r.get("touched_moved_box")) for r in results.values()),
        "replans_per_run": round(float(np.mean([r.get("replans", 0)
                                                for r in results.values()])), 2),
        "time_to_goal_median_s": round(float(np.median([r["sim_time_s"] for r in reached])),
                                       2) if reached else None,
        "replan_latency_p99_ms": round(float(np.percentile(latencies, 99)), 1)
        if latencies else None,
        # the replan alone (decided -> PlanAck), and the frame -> plan sent (no gait join)
        "replan_compute_p99_ms": round(float(np.percentile(replan_ms, 99)), 1)
        if replan_ms else None,
        "replan_sent_p99_ms": round(float(np.percentile(sent_ms, 99)), 1) if sent_ms else None,
        # the planning thread's CPU from the check to the PlanAck (what load does not inflate)
        "replan_cpu_p99_ms": round(float(np.percentile(cpu_ms, 99)), 1) if cpu_ms else None,
        "plan_switches": int(sum(r.get("replans", 0) for r in results.values())),
        "max_landing_error_m": round(max((r.get("max_footstep_error_m", 0.0)
                                          for r in results.values()), default=0.0), 5),
        "runs": len(results),
        "load_average_1min": float(uptime().split()[0]),
    }


def uptime() -> str:
    """The load averages (1, 5, 15 min): the runs share the machine."""
    with open("/proc/loadavg") as f:
        return " ".join(f.read().split()[:3])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="the first two scenarios")
    parser.add_argument("--out", default=str(ROOT / "out" / "explore"))
    parser.add_argument("--timeout", type=float, default=600.0, help="per run [s] wall time")
    parser.add_argument("--scenarios", default="", help="comma-separated names")
    parser.add_argument("--runs", type=int, default=1,
                        help="runs of each scenario (explore-moving-box: its box scripts in "
                             "turn, MOVE_BOX_VARIANTS)")
    parser.add_argument("--compare", action="store_true",
                        help="each scenario also with replans as before (the full planner "
                             "budget, the whole map's tables), the two in turns")
    args = parser.parse_args()
    names = [n for n in args.scenarios.split(",") if n] or list(
        SCENARIOS[:2] if args.quick else SCENARIOS)
    out = Path(args.out)
    results: dict[str, dict] = {}
    before: dict[str, dict] = {}
    if args.runs < 1:
        parser.error(f"--runs: must be at least 1, got {args.runs}")
    for name in names:
        for run in range(args.runs):
            label = name if args.runs == 1 else f"{name}-{run}"
            extra = move_box_args(name, run)
            if args.compare:
                before[label] = run_one(name, out / "before", args.timeout, BEFORE, extra,
                                        label)
            results[label] = run_one(name, out, args.timeout, (), extra, label)
    figures = report(results, "replans as shipped")
    if args.compare:
        old = report(before, "replans as before (" + ", ".join(BEFORE) + ")")
        figures.update({f"before_{key}": value for key, value in old.items()
                        if key in ("success_rate", "fall_rate", "touched_box_runs",
                                   "replan_latency_p99_ms",
                                   "replan_compute_p99_ms", "replan_sent_p99_ms",
                                   "replan_cpu_p99_ms",
                                   "plan_switches", "load_average_1min")})
    out.mkdir(parents=True, exist_ok=True)
    (out / "figures.json").write_text(json.dumps(figures) + "\n")
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
