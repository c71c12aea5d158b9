"""The robustness benchmark's verdict on a run: its failure kinds, landing errors, step times.

A run succeeds when the robot reached the goal, did not fall, executed every
planned step, and every landing was within 1 cm of its plan (the judge's
figures in summary.json); a failed run counts under the first kind of
:data:`KINDS` that applies. :func:`judge` writes the run's result.json.
"""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from robot_sim.landing_match import match_landings

LANDING_TOLERANCE = 0.01  # [m] issue 9: every landing within 1 cm of its plan
LEVEL_CHANGE = 0.005  # [m] a plan with a step changing height by more is a stairs run
KINDS = ("error", "timeout", "planner_failed", "fell", "step_unexecuted", "landing_off",
         "missed_goal")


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


def read_json(path: Path) -> dict[str, Any]:
    """A JSON object from ``path``; {} when it is missing, unreadable or not an object."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def judge(run: Run, keep_recording: bool) -> None:
    """Fill in the verdict of a finished run and write its result.json."""
    run.summary = read_json(run.directory / "summary.json")
    run.kinds = classify(run.summary, run.timed_out)
    run.ok = not run.kinds
    run.kind = run.kinds[0] if run.kinds else ""
    # a replanned walk: each landing against the plan executing when it landed (the stack
    # writes those steps to executed_plan.json; plan.json is the last plan alone)
    plan_doc = (read_json(run.directory / "executed_plan.json")
                or read_json(run.directory / "plan.json") or None)
    landings = read_json(run.directory / "judge.json").get("landings", [])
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
