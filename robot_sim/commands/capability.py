"""``stairs capability sweep --out FILE``: measure what the gait walks, write its contract.

Each trial of :data:`SWEEPS` (the sweep list, in one place) walks a short
footstep sequence in closed loop (:mod:`robot_sim.closed_loop`: the simulated
NAO driven by runtime's walking controller, lockstep) on flat ground, up a
full-width riser or down from a platform, and passes when the gait criteria
hold (:func:`robot_sim.closed_loop.passed`: no fall, finished, torso tilt under
10 deg, every landing within 1 cm and 3 deg of its plan). A limit of the
contract is the largest of its candidates that passed together with every
smaller one (candidates are tried in increasing order; the first failure ends
that limit's sweep); a limit whose first candidate fails gets that candidate's
floor value (no such step at all: 0, or the least the planner needs).

The sweeps walk 4-8 steps each. Whole plans walked through the stack (tens of
steps, ``bench/robustness.py``) found some limits tighter: they are
:data:`PLAN_LIMITS`, and the value written is the smaller of the sweep's and
the plan limit, with both in the file's comments. ``stairs capability sweep
--out config/capability.toml`` regenerates the shipped contract.

The file written is ``config/capability.toml``'s format (``runtime.capability``),
with what each sweep found as comments. About 25 closed-loop runs of 5-10 s
each: about 2.5 minutes on two cores (measured); ``--only LIMIT`` sweeps a
part and keeps the other values from ``--base``.

Exit codes: 0 the file was written, 2 bad input.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from protocol.errors import InputError
from protocol.scenario import Scenario, parse_scenario
from runtime.capability import SHIPPED, Capability, load_capability

Offset = tuple[float, float, float]  # (forward [m], lateral [m], yaw [rad]) of a left foot
NEUTRAL: Offset = (0.0, 0.11, 0.0)  # feet side by side, parallel
DEG = math.pi / 180.0


@dataclass(frozen=True)
class Trial:
    """One closed-loop run: the value of a limit it would establish, and what is walked.

    ``steps`` are (side, offset of the moving foot relative to the other one, in
    the left-foot convention); ``terrain`` is "flat", "rise" (a full-width riser
    of ``height`` ahead of the start toes) or "drop" (the robot starts on a
    platform of ``height`` whose edge is there). A trial with a ``scenario``
    (a file of config/scenarios) walks that scenario's hand-written footsteps
    instead (the thesis' staircases: each foot its own lane).
    """

    limit: str
    value: float
    steps: tuple[tuple[str, Offset], ...] = ()
    terrain: str = "flat"
    height: float = 0.0
    scenario: str = ""


def _step_to(p: Offset) -> tuple[tuple[str, Offset], ...]:
    """Each swing covers ``p`` once: p, neutral, in place, p with the other foot, ..."""
    n = NEUTRAL
    return (("left", p), ("right", n), ("left", n), ("right", p), ("left", n), ("right", n))


def _walk(p: Offset) -> tuple[tuple[str, Offset], ...]:
    """Every step is ``p``: each swing covers it twice."""
    return (("left", p), ("right", p)) * 3


def _turn_in_place(yaw: float) -> tuple[tuple[str, Offset], ...]:
    """The left foot turns out by ``yaw``, the right one follows parallel.

    Each foot rotates by ``yaw`` in its swing.
    """
    return (("left", (0.0, 0.11, yaw)), ("right", NEUTRAL)) * 3


def _after(first: Offset, second: Offset) -> tuple[tuple[str, Offset], ...]:
    """A pair of consecutive steps, then the feet brought together."""
    return (("left", first), ("right", second), ("left", NEUTRAL), ("right", NEUTRAL))


LONG: Offset = (0.17, 0.11, 0.0)  # the step that crosses a full-width riser
DOWN: Offset = LONG  # off a platform edge 8.5 cm ahead: the heel lands 1 cm past it

# The sweep list: limit -> trials in increasing order of the value they would establish.
SWEEPS: dict[str, tuple[Trial, ...]] = {
    "reach.forward_max": tuple(Trial("reach.forward_max", x, _step_to((x, 0.11, 0.0)))
                               for x in (0.10, 0.135, 0.17, 0.20)),
    "reach.backward_max": tuple(Trial("reach.backward_max", x, _step_to((-x, 0.11, 0.0)))
                                for x in (0.06, 0.10)),
    "reach.lateral_max": tuple(Trial("reach.lateral_max", y, _step_to((0.06, y, 0.0)))
                               for y in (0.12, 0.13, 0.14)),
    "reach.turn_out_max": tuple(Trial("reach.turn_out_max", a * DEG,
                                      _step_to((0.06, 0.11, a * DEG))) for a in (15.0, 30.0)),
    "swing.length_max": tuple(Trial("swing.length_max", 2 * x, _walk((x, 0.11, 0.0)))
                              for x in (0.08, 0.10, 0.12, 0.135)),
    "swing.turn_max": tuple(Trial("swing.turn_max", a * DEG, _turn_in_place(a * DEG))
                            for a in (15.0, 30.0)),
    # steps up and down as the thesis walks them (10 cm steps, each foot its own lane)
    "height.rise_max": tuple(Trial("height.rise_max", h, scenario=f"simple-staircase-{c}cm")
                             for h, c in ((0.02, 2), (0.03, 3), (0.04, 4))),
    "height.drop_max": (Trial("height.drop_max", 0.02, scenario="multiple-staircases-down"),
                        *(Trial("height.drop_max", h, _step_to(DOWN), "drop", h)
                          for h in (0.03, 0.04))),
    # 18 cm: the turned sole's heel corner still lands a centimetre past the edge
    "height.turn_rising_max": (Trial("height.turn_rising_max", 15.0 * DEG,
                                     _step_to((0.18, 0.11, 15.0 * DEG)), "rise", 0.02),),
    "height.turn_dropping_max": (Trial("height.turn_dropping_max", 15.0 * DEG,
                                       _step_to((0.18, 0.11, 15.0 * DEG)), "drop", 0.02),),
    "sequence.backward_after_forward_max": tuple(
        Trial("sequence.backward_after_forward_max", x,
              _after((x, 0.11, 0.0), (-0.06, 0.11, 0.0))) for x in (0.06, 0.10, 0.17)),
    "sequence.turn_reversal": (Trial("sequence.turn_reversal", 1.0,
                                     _walk((0.06, 0.11, 15.0 * DEG))),),
}
# what a limit is when even its first trial fails
FLOOR: dict[str, float] = {
    "reach.forward_max": 0.10, "reach.backward_max": 0.0, "reach.lateral_max": 0.11,
    "reach.turn_out_max": 0.0, "swing.length_max": 0.12, "swing.turn_max": 0.0,
    "height.rise_max": 0.0, "height.drop_max": 0.0, "height.turn_rising_max": 0.0,
    "height.turn_dropping_max": 0.0, "sequence.backward_after_forward_max": 0.0,
    "sequence.turn_reversal": 0.0,
}
MARGIN = {"reach.turn_out_max": 0.005, "swing.turn_max": 0.005,  # [rad] round-off
          "height.turn_rising_max": 0.005, "height.turn_dropping_max": 0.005,
          "swing.length_max": 0.005, "reach.lateral_max": 0.005}  # [m] lateral drift
EDGE = 0.075 + 0.01  # [m] riser or platform edge ahead of the start sole centres

# Limits that whole plans walked through the stack hold tighter than the short sweeps:
# limit -> (value, why). Each of these changes the plans the planner makes, so each is
# loosened only after a robustness run of plans that use it (bench/robustness.py).
PLAN_LIMITS: dict[str, tuple[float, str]] = {
    "swing.length_max": (0.21, "2 x 13.5 cm swings landed 1.3 cm off in long plans; a 17 cm "
                               "step chained with a 10 cm one is not walked through the stack"),
    "swing.turn_max": (0.27, "turning in place at 15 deg per swing is what the stack walks "
                             "(turn-180 trials); 30 deg swings are untried in long plans"),
    "sequence.backward_after_forward_max": (
        0.10, "the fall diagnosis (issue 10): a backward step after a long one left the "
              "trailing foot 13 cm behind, the hip pitch at its limit"),
    "sequence.turn_reversal": (0.0, "the fall diagnosis (issue 10): turn reversals inside one "
                                    "stride fell; plans without them turn smoothly"),
}
SCENARIOS = SHIPPED.parent / "scenarios"


def trial_world(trial: Trial) -> Scenario:
    """The terrain of a trial (the robot at the origin, facing +x)."""
    patches: list[dict[str, Any]] = []
    if trial.terrain == "rise":
        patches = [{"center": [EDGE + 1.0, 0.0], "size": [2.0, 2.0], "height": trial.height}]
    elif trial.terrain == "drop":
        patches = [{"center": [EDGE - 1.0, 0.0], "size": [2.0, 2.0], "height": trial.height}]
    return parse_scenario({"name": f"capability-{trial.limit}", "robot": {"start": [0, 0, 0]},
                           "goal": {"position": [1.0, 0.0]}, "map": {"source": "ground-truth"},
                           "patch": patches})


def trial_steps(trial: Trial, left: np.ndarray, right: np.ndarray
                ) -> list[tuple[str, np.ndarray]]:
    """The trial's footsteps as poses from the robot's own start soles."""
    feet = {"left": np.asarray(left, dtype=np.float64).copy(),
            "right": np.asarray(right, dtype=np.float64).copy()}
    start_z = float(feet["left"][2])
    out = []
    for side, (dx, dy, dyaw) in trial.steps:
        support = feet["right" if side == "left" else "left"]
        if side == "right":
            dy, dyaw = -dy, -dyaw
        c, s = math.cos(float(support[3])), math.sin(float(support[3]))
        pose = np.array([support[0] + c * dx - s * dy, support[1] + s * dx + c * dy, start_z,
                         support[3] + dyaw])
        beyond = pose[0] > EDGE
        if trial.terrain == "rise":
            pose[2] = trial.height if beyond else 0.0
        elif trial.terrain == "drop":
            pose[2] = 0.0 if beyond else trial.height
        feet[side] = pose
        out.append((side, pose))
    return out


def run_trial(trial: Trial, overrides: tuple[str, ...] = ()) -> dict[str, Any]:
    """Walk one trial in closed loop; its figures and whether it passed."""
    from robot_sim.closed_loop import passed, run_closed_loop
    from runtime.gait.controller import simulated_nao_params
    from runtime.gait.plan import plan_from_steps

    params = simulated_nao_params(overrides)
    if trial.scenario:
        from protocol.scenario import load_scenario

        result = run_closed_loop(load_scenario(SCENARIOS / f"{trial.scenario}.toml"),
                                 params=params)
    else:
        apex = 0.03 if trial.terrain != "flat" else 0.02  # [m] as the primitive sweep walks

        def build(left: np.ndarray, right: np.ndarray) -> Any:
            return plan_from_steps(left, right, trial_steps(trial, left, right), apex=apex)

        result = run_closed_loop(trial_world(trial), build, params=params)
    return {"limit": trial.limit, "value": trial.value, "passed": bool(passed(result)),
            "fell": result.fell, "tilt_deg": round(result.max_torso_tilt_deg, 1),
            "landing_error_m": round(result.max_position_error, 4),
            "steps": f"{len(result.landings)}/{result.steps_planned}"}


def derive(rows: list[dict[str, Any]]) -> dict[str, float]:
    """Each swept limit from its trials' rows (in :data:`SWEEPS` order).

    The largest value that passed with every smaller one, else the limit's floor.
    """
    out: dict[str, float] = {}
    for limit in SWEEPS:
        mine = [r for r in rows if r["limit"] == limit]
        if not mine:
            continue
        value = FLOOR[limit]
        for row in sorted(mine, key=lambda r: r["value"]):
            if not row["passed"]:
                break
            value = row["value"] + MARGIN.get(limit, 0.0)
        out[limit] = value
    return out


def within_plan_limits(found: dict[str, float]) -> dict[str, float]:
    """The swept limits, each no looser than its :data:`PLAN_LIMITS` value."""
    return {limit: min(value, PLAN_LIMITS[limit][0]) if limit in PLAN_LIMITS else value
            for limit, value in found.items()}


def _set(table: dict[str, Any], dotted: str, value: float) -> None:
    section, key = dotted.split(".", 1)
    if key == "turn_reversal":
        table[section][key] = bool(value > 0.5)
    else:
        table[section][key] = round(float(value), 4)


SECTIONS = ("reach", "swing", "height", "sequence", "timing")


def capability_toml(base: Capability, found: dict[str, float], rows: list[dict[str, Any]],
                    command: str) -> str:
    """The capability file text: ``base`` with the ``found`` limits, each sweep as comments.

    A found limit is written no looser than :data:`PLAN_LIMITS`; ``[timing]`` (what the
    gait runs, not swept) is the base file's.
    """
    table: dict[str, Any] = {section: vars(getattr(base, section)).copy()
                             for section in SECTIONS}
    for dotted, value in within_plan_limits(found).items():
        _set(table, dotted, value)
    notes: dict[str, list[str]] = {}
    for row in rows:
        notes.setdefault(row["limit"], []).append(
            f"{row['value']:.4g} {'pass' if row['passed'] else 'FAIL'} (tilt {row['tilt_deg']} "
            f"deg, landing {100 * row['landing_error_m']:.1f} cm, {row['steps']})")
    lines = [
        "# What the gait can walk: the capability contract (runtime/capability.py).",
        "# The planner plans only footsteps within it (config/planner.toml:",
        "# planner.capability) and the gait daemon refuses a plan with any other",
        "# (config/gait.toml: limits.capability). Poses are sole centres; \"relative\" =",
        "# the landing foot in the frame of the support foot, for a left foot (a right",
        "# foot mirrored); a positive turn points away from the support.",
        f"# Written by `{command}` (robot_sim/commands/capability.py); values not swept are",
        "# kept from the base file.",
        f"robot = {json.dumps(base.robot)}",
        "source = " + json.dumps(f"closed-loop sweeps of {', '.join(sorted(found)) or 'nothing'}"
                                 ", within the plan limits; the rest kept from the base file"),
    ]
    for section in SECTIONS:
        lines += ["", f"[{section}]"]
        meta = {f.name: f.metadata for f in dataclasses.fields(getattr(base, section))}
        for key, value in table[section].items():
            text = ("true" if value else "false") if isinstance(value, bool) else repr(value)
            unit, doc = meta[key].get("unit", ""), meta[key].get("doc", "")
            lines.append(f"{key} = {text}  # " + (f"[{unit}] " if unit else "") + doc)
            dotted = f"{section}.{key}"
            for note in notes.get(dotted, []):
                lines.append(f"#   swept: {note}")
            if dotted in found and dotted in PLAN_LIMITS and found[dotted] > PLAN_LIMITS[dotted][0]:
                lines.append(f"#   plan limit (the sweep found {found[dotted]:.4g}): "
                             f"{PLAN_LIMITS[dotted][1]}")
    return "\n".join(lines) + "\n"


def _shown(path: str) -> str:
    """``path`` as the file's header names it: relative to the checkout when inside it."""
    resolved = Path(path).resolve()
    root = SHIPPED.parent.parent
    return str(resolved.relative_to(root)) if resolved.is_relative_to(root) else resolved.name


def add_arguments(parser: argparse.ArgumentParser, name: str) -> None:
    """Declare ``stairs capability sweep --out FILE [--only LIMIT] [--base FILE] [--set K=V]``."""
    sub = parser.add_subparsers(dest="capability_command", required=True,
                                parser_class=type(parser))
    sweep = sub.add_parser("sweep", help="walk the gait sweeps in closed loop and write the "
                                         "capability file")
    sweep.add_argument("--out", required=True, help="capability TOML to write")
    sweep.add_argument("--only", action="append", default=[], metavar="LIMIT",
                       help=f"sweep only this limit (repeatable; one of {', '.join(SWEEPS)})")
    sweep.add_argument("--base", default=str(SHIPPED),
                       help="values for what is not swept (default config/capability.toml)")
    sweep.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                       dest="overrides", help="walking controller setting (repeatable)")


def run(args: argparse.Namespace, progress: Callable[[str], None] = print) -> int:
    """Run the sweeps and write the file; InputError (exit 2) for bad input."""
    if args.capability_command != "sweep":
        raise InputError(f"unknown subcommand {args.capability_command!r}", field="command")
    unknown = [limit for limit in args.only if limit not in SWEEPS]
    if unknown:
        raise InputError(f"unknown limit {unknown[0]!r} (one of {', '.join(SWEEPS)})",
                         field="--only")
    out_dir = os.path.dirname(os.path.abspath(args.out))
    if not os.path.isdir(out_dir):
        raise InputError(f"no such folder: {out_dir}", field="--out")
    base = load_capability(args.base)
    limits = args.only or list(SWEEPS)
    rows: list[dict[str, Any]] = []
    for limit in limits:
        for trial in SWEEPS[limit]:
            row = run_trial(trial, tuple(args.overrides))
            rows.append(row)
            progress(f"{limit} = {trial.value:.4g}: {'pass' if row['passed'] else 'FAIL'} "
                     f"(tilt {row['tilt_deg']} deg, landing {row['landing_error_m']} m, "
                     f"{row['steps']})")
            if not row["passed"]:
                break  # larger candidates of this limit are not tried
    found = derive(rows)
    command = "stairs capability sweep --out " + _shown(args.out) + "".join(
        f" --only {limit}" for limit in args.only)
    text = capability_toml(base, found, rows, command)
    tomllib.loads(text)  # the file reads back
    tmp = f"{args.out}.tmp"
    with open(tmp, "w", encoding="utf-8") as handle:
        handle.write(text)
    load_capability(tmp)  # and is a valid contract, before it replaces anything
    os.replace(tmp, args.out)
    progress(f"{args.out}: " + ", ".join(f"{k} = {v:.4g}" for k, v in found.items()))
    return 0
