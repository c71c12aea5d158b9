"""bench/planning.py's load checks: the same plans beside CPU hogs, and another revision's tables.

A helper of the benchmark (``make bench`` runs only ``bench/[!_]*.py``).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from protocol.scenario import Scenario
from runtime.capability import Capability
from runtime.planning import Goal, Planner, PlannerConfig
from runtime.planning.model import PlanResult, Stance

ROOT = Path(__file__).resolve().parents[2]  # bench/support/ -> the checkout


def _support_yaw(start: Stance) -> float:
    """Yaw [rad] of the start's support foot: the origin of the heuristic's yaw lattice."""
    return float(getattr(start, start.support).yaw)


def _footsteps_of(result: PlanResult) -> list[tuple]:
    """A plan's footsteps as plain numbers (two plans are the same plan when these are equal)."""
    return [(s.side, *map(float, s.pose), float(s.swing_height)) for s in result.footsteps]


def plans_under_cpu_hog(worlds: list[Scenario], config: PlannerConfig,
                        capability: Capability | None, table: dict) -> dict:
    """Plan every map again (seed 0) with every core busy; compare with the quiet plans."""
    hogs = [subprocess.Popen([sys.executable, "-c", HOG_SCRIPT, str(HOG_SECONDS)])
            for _ in range(os.cpu_count() or 2)]
    rows = {}
    try:
        for sc in worlds:
            planner = Planner(sc.rasterise(), config, capability)
            start = planner.start_stance(*sc.start)
            result = planner.plan(start, Goal(*sc.goal_position, sc.goal_radius), seed=0,
                                  algorithm="anytime")
            rows[sc.name] = {"equal": _footsteps_of(result) == table[sc.name]["anytime_footsteps"],
                             "ms": result.stats.time_ms, "capped": result.stats.capped,
                             "quiet_ms": table[sc.name]["anytime"][0]["ms"]}
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait(5)
    return rows


HOG_SECONDS = 900  # [s] each hog stops itself after this long, whatever happens to the bench
HOG_SCRIPT = "import sys, time\nt = time.time() + float(sys.argv[1])\nwhile time.time() < t: pass\n"

BASELINE_SCRIPT = """
import sys, time, json
import numpy as np
from protocol.mapfile import GridMap
from runtime.planning import Goal, Planner
from runtime.planning.config import load_planning
try:
    from runtime.planning.cost_to_go import CostToGo
except ImportError:  # before the heuristic had a module of its own
    from runtime.planning.astar import CostToGo
setup = load_planning(sys.argv[1], list(sys.argv[3:]))
maps = np.load(sys.argv[2])
out = {}
for k, name in enumerate(json.loads(str(maps["names"]))):
    grid = GridMap(elevation=maps[f"elevation{k}"], resolution=float(maps[f"resolution{k}"]),
                   origin=maps[f"origin{k}"])
    planner = Planner(grid, setup.config, setup.capability)
    goal = Goal(*maps[f"goal{k}"])
    yaw0 = float(maps[f"yaw0{k}"])
    if k == 0:
        CostToGo(planner.checker, goal, yaw0, True)  # compiled (or loaded) first
    wall, cpu = time.perf_counter(), time.thread_time()
    CostToGo(planner.checker, goal, yaw0, True)
    out[name] = {"wall_ms": 1e3 * (time.perf_counter() - wall),
                 "cpu_ms": 1e3 * (time.thread_time() - cpu)}
print(json.dumps(out))
"""


def baseline_builds(rev: str, worlds: list[Scenario], config: PlannerConfig,
                    overrides: list[str]) -> dict | None:
    """The heuristic tables of every map built by the code of git revision ``rev``."""
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / "tree"
        tree.mkdir()
        try:
            archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev], check=True,
                                     capture_output=True, timeout=120).stdout
            subprocess.run(["tar", "-x", "-C", str(tree)], input=archive, check=True,
                           timeout=120)
            arrays: dict[str, np.ndarray] = {"names": np.array(json.dumps(
                [sc.name for sc in worlds]))}
            for k, sc in enumerate(worlds):
                grid = sc.rasterise()
                planner = Planner(grid, config)
                arrays[f"elevation{k}"] = grid.elevation
                arrays[f"resolution{k}"] = np.array(grid.resolution)
                arrays[f"origin{k}"] = np.asarray(grid.origin)
                arrays[f"goal{k}"] = np.array([*sc.goal_position, sc.goal_radius])
                arrays[f"yaw0{k}"] = np.array(_support_yaw(planner.start_stance(*sc.start)))
            np.savez(Path(tmp) / "maps.npz", **arrays)  # type: ignore[arg-type]
            out = subprocess.run([sys.executable, "-c", BASELINE_SCRIPT,
                                  str(tree / "config" / "planner.toml"),
                                  str(Path(tmp) / "maps.npz"), *overrides],
                                 check=True, capture_output=True, text=True, timeout=1800,
                                 cwd=tree, env={**os.environ, "PYTHONPATH": str(tree)})
            return json.loads(out.stdout.strip().splitlines()[-1])  # type: ignore[no-any-return]
        except (subprocess.SubprocessError, OSError, ValueError) as exc:
            print(f"(no baseline figures for {rev}: {exc})", file=sys.stderr)
            return None
