"""Scenario tools: ``stairs scenario map`` and ``stairs scenario generate``.

``stairs scenario map FILE --out MAP.npz`` rasterises the ground truth: the
DESIGN 4.1 elevation map of the scenario's terrain (floor plus patches),
sampled at cell centres, with no unknown cells, which is what the planner uses
when a scenario says ``source = "ground-truth"``.

``stairs scenario generate --family F --seed S --out FILE.toml`` writes a
seeded World of Stairs scenario (:mod:`robot_sim.scenario_gen`) whose goal the
planner reaches on the ground-truth map under the rules of
``config/planner.toml`` (``--planner-config``) with the ``--catalogue`` preset.
One seed, one file. Seeds 0-99 are for development; the robustness benchmark
(``bench/robustness.py``) reports on seeds from 1000 up.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

import numpy as np

from protocol.errors import InputError
from protocol.mapfile import save_map
from protocol.scenario import load_scenario
from robot_sim import scenario_gen
from robot_sim.scenario_toml import scenario_toml
from runtime.capability import Capability
from runtime.planning.config import PlannerConfig

PLANNER_CONFIG = Path(__file__).resolve().parents[2] / "config" / "planner.toml"


def add_arguments(parser: argparse.ArgumentParser, name: str) -> None:
    """Declare ``stairs scenario map`` and ``stairs scenario generate``."""
    sub = parser.add_subparsers(dest="scenario_command", required=True,
                                parser_class=type(parser))
    map_parser = sub.add_parser("map", help="rasterise a scenario's ground truth to a map file")
    map_parser.add_argument("file", help="scenario TOML (DESIGN 4.2)")
    map_parser.add_argument("--out", required=True, help="map file to write (.npz, DESIGN 4.1)")
    map_parser.add_argument("--resolution", type=float, default=None,
                            help="cell size [m] (default: the scenario's map.resolution)")
    map_parser.add_argument("--margin", type=float, default=0.5,
                            help="floor around start, goal and patches [m] (default 0.5)")
    gen = sub.add_parser("generate", help="write a seeded World of Stairs scenario")
    gen.add_argument("--family", required=True, choices=scenario_gen.FAMILIES,
                     help="kind of world (robot_sim.scenario_gen)")
    gen.add_argument("--seed", required=True, type=int,
                     help="generator seed >= 0 (0-99: development; 1000 up: the benchmark)")
    gen.add_argument("--out", required=True, help="scenario file to write (.toml, DESIGN 4.2)")
    gen.add_argument("--map", dest="map_source", choices=scenario_gen.MAP_SOURCES,
                     default="ground-truth",
                     help="where the planner's map comes from in a run (default ground-truth)")
    gen.add_argument("--planner-config", default=str(PLANNER_CONFIG),
                     help="planner daemon TOML whose R1-R3 the goal must be reachable under "
                          "(default config/planner.toml)")
    gen.add_argument("--catalogue", choices=("default", "thesis"), default="default",
                     help="primitive preset of the reachability check (default: default, the "
                          "least that crosses a full-width riser)")


def run(args: argparse.Namespace) -> int:
    """Run the chosen scenario subcommand; return the exit code."""
    if args.scenario_command == "map":
        return _map(args)
    if args.scenario_command == "generate":
        return _generate(args)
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


def check_config(planner_config: str | os.PathLike[str] = PLANNER_CONFIG,
                 catalogue: str = "default") -> PlannerConfig:
    """The reachability check's planner configuration, from a planner daemon TOML."""
    from runtime.config import load_config
    from runtime.daemons.planner import PlannerDaemonConfig

    daemon = load_config(PlannerDaemonConfig, os.fspath(planner_config), [])
    return scenario_gen.reachability_config(daemon.planner, catalogue)


def check_capability(planner_config: str | os.PathLike[str] = PLANNER_CONFIG
                     ) -> Capability | None:
    """The capability contract the planner daemon of ``planner_config`` plans within."""
    from runtime.planning.config import load_planning

    return load_planning(os.fspath(planner_config)).capability


def generate_scenario(family: str, seed: int, check: PlannerConfig,
                      map_source: str = "ground-truth",
                      capability: Capability | None = None) -> scenario_gen.Generated:
    """The scenario of ``family`` for ``seed``, named ``FAMILY-SEED``.

    ``capability``: the reachability check's plan keeps to it (as the planner
    daemon's plans do: :func:`check_capability`).
    """
    if seed < 0:
        raise InputError(f"must be >= 0, got {seed}", field="--seed")
    return scenario_gen.generate(family, np.random.default_rng(seed), check,
                                 name=f"{family}-{seed}", map_source=map_source,
                                 capability=capability)


def write_generated(path: str | os.PathLike[str], generated: scenario_gen.Generated,
                    seed: int, catalogue: str = "default") -> None:
    """Write the scenario file atomically, with how it was made in its comments."""
    info = generated.info
    comments = (
        f"Generated by `stairs scenario generate --family {info['family']} --seed {seed}` "
        f"(robot_sim.scenario_gen).",
        f"Reachability: the planner found a plan of {info.get('check_steps', '?')} steps on "
        f"the ground-truth map (R1-R3 of the planner config, {catalogue} catalogue); "
        f"draw {info['draws']}, check {info['checks']}.",
        "Run: stairs sim run --scenario THIS_FILE --headless --out DIR",
    )
    target = os.fspath(path)
    tmp = target + ".tmp"
    with open(tmp, "w") as handle:
        handle.write(scenario_toml(generated.document, comments))
    os.replace(tmp, target)


def _generate(args: argparse.Namespace) -> int:
    out_dir = os.path.dirname(os.path.abspath(args.out))
    if not os.path.isdir(out_dir):
        raise InputError(f"no such directory: {out_dir}", field="--out")
    check = check_config(args.planner_config, args.catalogue)
    generated = generate_scenario(args.family, args.seed, check, args.map_source,
                                  check_capability(args.planner_config))
    if generated.scenario is None:
        raise scenario_gen.refusal_error(generated)
    write_generated(args.out, generated, args.seed, args.catalogue)
    info = generated.info
    print(f"{args.out}: {info['family']} seed {args.seed}, {len(generated.document['patch'])} "
          f"patches, goal {info['goal_distance_m']:.2f} m {info['bearing']} "
          f"({info['bearing_deg']:+.0f} deg), planner check {info.get('check_steps')} steps")
    return 0
