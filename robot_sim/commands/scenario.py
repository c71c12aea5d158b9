"""Scenario tools: ``stairs scenario map FILE --out MAP.npz`` rasterises the ground truth.

The map is the DESIGN 4.1 elevation map of the scenario's terrain (floor plus
patches), sampled at cell centres, with no unknown cells: what the planner
uses when a scenario says ``source = "ground-truth"``.
"""

from __future__ import annotations

import argparse
import math

from protocol.errors import InputError
from protocol.mapfile import save_map
from protocol.scenario import load_scenario


def add_arguments(parser: argparse.ArgumentParser, name: str) -> None:
    """Declare ``stairs scenario map FILE --out MAP.npz [--resolution R] [--margin M]``."""
    sub = parser.add_subparsers(dest="scenario_command", required=True,
                                parser_class=type(parser))
    map_parser = sub.add_parser("map", help="rasterise a scenario's ground truth to a map file")
    map_parser.add_argument("file", help="scenario TOML (DESIGN 4.2)")
    map_parser.add_argument("--out", required=True, help="map file to write (.npz, DESIGN 4.1)")
    map_parser.add_argument("--resolution", type=float, default=None,
                            help="cell size [m] (default: the scenario's map.resolution)")
    map_parser.add_argument("--margin", type=float, default=0.5,
                            help="floor around start, goal and patches [m] (default 0.5)")


def run(args: argparse.Namespace) -> int:
    """Run the chosen scenario subcommand; return the exit code."""
    if args.scenario_command == "map":
        return _map(args)
    raise InputError(f"unknown subcommand {args.scenario_command!r}", field="command")


def _map(args: argparse.Namespace) -> int:
    if args.resolution is not None and (not math.isfinite(args.resolution)
                                        or not 0.001 <= args.resolution <= 1.0):
        raise InputError(f"must be in [0.001, 1] m, got {args.resolution}", field="--resolution")
    if not math.isfinite(args.margin) or args.margin < 0.0:
        raise InputError(f"must be >= 0 m, got {args.margin}", field="--margin")
    scenario = load_scenario(args.file)
    grid = scenario.rasterise(args.resolution, margin=args.margin)
    save_map(args.out, grid)
    ny, nx = grid.elevation.shape
    print(f"{args.out}: {nx} x {ny} cells of {grid.resolution} m, origin "
          f"({grid.origin[0]:.3f}, {grid.origin[1]:.3f}) m, heights "
          f"{float(grid.elevation.min()):.3f} .. {float(grid.elevation.max()):.3f} m")
    return 0
