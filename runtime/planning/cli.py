"""Plan footsteps on an elevation map: ``stairs plan`` (DESIGN 4.3).

``stairs plan --map MAP.npz --start X,Y,YAW --goal X,Y [--goal-radius R]
[--seed S] [--config FILE] [--set key=value ...] --json``

Exit codes: 0 a plan was found, 3 no plan found, 2 bad input (one line on
stderr naming the problem).
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from protocol.errors import InputError
from protocol.mapfile import load_map
from runtime.planning.config import load_planning
from runtime.planning.model import Goal
from runtime.planning.plan_message import result_document
from runtime.planning.planner import Planner

EXIT_OK = 0
EXIT_BAD_INPUT = 2
EXIT_NO_PLAN = 3


def add_arguments(parser: argparse.ArgumentParser, name: str = "plan") -> None:
    """Declare the ``stairs plan`` options."""
    parser.add_argument("--map", required=True, metavar="MAP.npz",
                        help="elevation map (DESIGN 4.1)")
    parser.add_argument("--start", required=True, metavar="X,Y,YAW",
                        help="feet midpoint [m] and heading [rad]")
    parser.add_argument("--goal", required=True, metavar="X,Y", help="goal centre [m]")
    parser.add_argument("--goal-radius", type=float, default=None, metavar="R",
                        help="goal circle radius [m] (default: config goal_radius, 0.10)")
    parser.add_argument("--seed", type=int, default=None, metavar="S",
                        help="random seed (default: the daemon file's seed, else 0)")
    parser.add_argument("--config", default=None, metavar="FILE",
                        help="planner TOML config, or the planner daemon's own file "
                             "(config/planner.toml: then this plans exactly as the daemon)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        dest="overrides", help="override a config value (repeatable)")
    parser.add_argument("--json", action="store_true", help="print the DESIGN 4.3 JSON document")


def _numbers(text: str, count: int, option: str) -> tuple[float, ...]:
    parts = text.split(",")
    if len(parts) != count:
        raise InputError(f"expected {count} comma-separated numbers, got {text!r}",
                         field=option)
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        raise InputError(f"expected numbers, got {text!r}", field=option) from None
    if not all(math.isfinite(v) for v in values):
        raise InputError(f"must be finite, got {text!r}", field=option)
    return values


def run(args: argparse.Namespace) -> int:
    """Plan and print; InputError (exit 2) for bad input."""
    start = _numbers(args.start, 3, "--start")
    goal_xy = _numbers(args.goal, 2, "--goal")
    setup = load_planning(args.config, args.overrides)
    config = setup.config
    radius = config.goal_radius if args.goal_radius is None else args.goal_radius
    if not (math.isfinite(radius) and radius > 0.0):
        raise InputError(f"must be a positive number of metres, got {radius}",
                         field="--goal-radius")
    seed = args.seed if args.seed is not None else (setup.seed or 0)
    if seed < 0:
        raise InputError(f"must be >= 0, got {seed}", field="--seed")
    grid = load_map(args.map)
    x_min, x_max, y_min, y_max = grid.extent
    if not grid.contains(start[0], start[1]):
        raise InputError(f"({start[0]}, {start[1]}) is off the map (x {x_min:.3f} .. "
                         f"{x_max:.3f}, y {y_min:.3f} .. {y_max:.3f})", field="--start")
    if not grid.contains(*goal_xy):
        raise InputError(f"({goal_xy[0]}, {goal_xy[1]}) is off the map (x {x_min:.3f} .. "
                         f"{x_max:.3f}, y {y_min:.3f} .. {y_max:.3f})", field="--goal")
    planner = Planner(grid, config, setup.capability)
    try:
        stance = planner.start_stance(start[0], start[1], start[2])
    except ValueError as exc:
        raise InputError(str(exc), field="--start") from None
    result = planner.plan(stance, Goal(goal_xy[0], goal_xy[1], radius), seed=seed)
    if result.stats.capped:
        print(f"stairs plan: warning: the {config.anytime.time_cap} s CPU-time cap cut the "
              "search (the plan depends on this machine's speed)", file=sys.stderr)
    if args.json:
        json.dump(result_document(result, config.foot), sys.stdout)
        sys.stdout.write("\n")
    else:
        stats = result.stats
        print(f"{result.status}: {len(result.footsteps)} footsteps, tree {stats.tree_size}, "
              f"{stats.iterations} iterations, {stats.time_ms:.1f} ms"
              + (f" ({result.reason})" if result.reason else ""))
        for step in result.footsteps:
            print(f"  {step.side:5s} x {step.x:7.3f} y {step.y:7.3f} z {step.z:6.3f} "
                  f"yaw {step.yaw:6.3f} apex {step.swing_height:.3f}")
    return EXIT_OK if result.ok else EXIT_NO_PLAN
