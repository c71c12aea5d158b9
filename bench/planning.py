"""Benchmark: the footstep planner beside the thesis' Table 5.1, and the anytime plans against A*.

1. Algorithm 1 (RRT, default configuration) on every scenario over N seeds:
   success rate, median and p90 planning time, median tree size and steps. Two
   noisy maps with the thesis' 7 mm R2 tolerance: the map the simulated Xtion
   builds of stair-climbing-unknown (``stairs map``; the thesis' "Stair Climbing
   on the map from depth"), and its ground truth plus 2 mm Gaussian noise.
2. The shipped planner (``config/planner.toml``: anytime, its counted budget)
   against plain A* (weight 1, the cheapest plan under the same catalogue,
   checks and step cost, up to the state quantum) on every thesis scenario and
   on generated World of Stairs maps (``robot_sim.scenario_gen``: platforms to
   walk around, full-width stairs, boxes on steps; goals ahead, beside and
   behind). Per plan: steps, cost, total turning (the moving feet's yaw
   changes) and reversals (forward/backward and turning direction flips).
3. ``first_plan_cold_ms``: a fresh process with an empty numba cache runs the
   planner daemon's warm-up, then plans obstacle-avoidance: that plan's time.

4. The heuristic tables (``cost_to_go.CostToGo`` with the lattice and per-foot
   bounds: the costly part of a plan on a new map, paid once per map and goal)
   built on every map of part 2: wall and CPU time. ``--baseline REV`` builds
   the same tables with the code of git revision REV in a subprocess, in the
   same run, side by side.
5. Under a CPU hog (two busy processes, one per core): every map of part 2
   planned again by the shipped planner (seed 0) while they run; the plan must
   be the one made on the quiet machine (``plans_equal_under_cpu_hog``).

``--against KEY=VALUE`` (repeatable) plans every map of part 2 a second time
with the shipped configuration so changed (for example the anytime passes of
an earlier version) and shows its cost ratio and time beside the shipped one's,
measured in the same run on the same machine load.

Times are ``PlanResult.stats.time_ms`` on a warm planner (numba kernels
compiled and cached first); ``prep`` is building the Planner for a map (the
terrain envelope), paid once per map. The anytime budget is counted
(iterations and expansions), so its plans do not depend on this machine's
speed; ``anytime_steps_vs_optimal_500ms`` (the DESIGN 4.4 key) is the ratio of
its steps to A*'s at the end of that budget.

Usage: python bench/planning.py [--quick] [--against KEY=VALUE ...] [--baseline REV] [--no-hog]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from support.planning_hogs import _footsteps_of, _support_yaw, baseline_builds, plans_under_cpu_hog

from protocol.mapfile import GridMap, load_map
from protocol.scenario import Scenario, load_scenario
from runtime.capability import Capability
from runtime.config import load_config
from runtime.planning import Goal, Planner, PlannerConfig
from runtime.planning.config import load_planning
from runtime.planning.model import PlanResult

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ROOT / "config" / "scenarios"
SHIPPED = ROOT / "config" / "planner.toml"
THESIS = {"obstacle-avoidance": (31, 488, 70.0),
          "depth map": (10, 454, 331.0)}  # steps, tree, ms (C++, i5-5257U)
DEPTH_TOLERANCE = ("feasibility.flatness_tolerance=0.007",)
# what `stairs sim run` sets for a ground-truth map (runtime/stack.py)
EXACT_MAP = ("feasibility.flatness_tolerance=0.0", "feasibility.footprint_margin=0.0")
GENERATED_FAMILIES = ("platforms", "stairs-up", "mixed", "stairs-up-down")
GENERATED_SEED = 20_100  # base seed of the generated maps (not one developed on)
ASTAR_EXPANSIONS = (400_000, 3_000_000)  # --quick, full: the full run lets A* finish


def depth_map(sc_path: Path) -> GridMap | None:
    """The simulated camera's map of a scenario (``stairs map``), or None if unavailable."""
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "depth.npz")
        try:
            subprocess.run([sys.executable, "-m", "runtime.cli", "map", "--scenario",
                            str(sc_path), "--out", out], check=True, capture_output=True,
                           timeout=300)
            return load_map(out)
        except (subprocess.SubprocessError, OSError) as exc:
            print(f"(no depth map: {exc})", file=sys.stderr)
            return None


def noisy(grid: GridMap, sigma: float) -> GridMap:
    """Ground truth plus Gaussian noise [m]."""
    rng = np.random.default_rng(0)
    noise = rng.normal(0.0, sigma, grid.elevation.shape).astype(np.float32)
    return GridMap(elevation=grid.elevation + noise, resolution=grid.resolution,
                   origin=grid.origin)


def run_rrt(sc: Scenario, grid: GridMap, config: PlannerConfig, seeds: int) -> dict:
    """Plan ``seeds`` times; summary figures."""
    t0 = time.perf_counter()
    planner = Planner(grid, config)
    prep_ms = 1e3 * (time.perf_counter() - t0)
    start = planner.start_stance(*sc.start)
    goal = Goal(*sc.goal_position, sc.goal_radius)
    planner.plan(start, goal, seed=10_000)  # warm-up (kernels loaded)
    times, trees, steps, ok = [], [], [], []
    for seed in range(seeds):
        result = planner.plan(start, goal, seed=seed)
        times.append(result.stats.time_ms)
        trees.append(result.stats.tree_size)
        ok.append(result.ok)
        if result.ok:
            steps.append(len(result.footsteps))
    return {"success": float(np.mean(ok)), "median_ms": float(np.median(times)),
            "p90_ms": float(np.percentile(times, 90)), "tree": float(np.median(trees)),
            "steps": float(np.median(steps)) if steps else float("nan"), "prep_ms": prep_ms,
            "n": seeds}


# -- what a walker notices in a plan -------------------------------------------------------

def _wrap(angle: float) -> float:
    return math.remainder(angle, 2.0 * math.pi)


def walk_figures(result: PlanResult) -> dict:
    """Steps, cost, total turning [rad] and reversals of a plan (computed from its footsteps).

    Turning: the sum of each moving foot's yaw change. Reversals: a step whose
    offset along the other foot is backward after a forward one (or forward
    after a backward one), or whose turn (relative to the other foot) goes the
    other way than the step before.
    """
    # each foot's last pose (x, y, z, yaw), float64 [4] as a Footstep's pose
    feet = {"left": result.start.left.as_array(), "right": result.start.right.as_array()}
    turning = 0.0
    reversals = 0
    previous = (0.0, 0.0)  # (forward [m], turn [rad]) of the last step
    for step in result.footsteps:
        other = feet["right" if step.side == "left" else "left"]
        c, s = math.cos(other[3]), math.sin(other[3])
        forward = c * (step.x - other[0]) + s * (step.y - other[1])
        turn = _wrap(step.yaw - other[3])
        turning += abs(_wrap(step.yaw - feet[step.side][3]))
        if previous[0] * forward < 0.0 and min(abs(previous[0]), abs(forward)) > 0.005:
            reversals += 1
        if previous[1] * turn < 0.0 and min(abs(previous[1]), abs(turn)) > 1e-3:
            reversals += 1
        previous = (forward, turn)
        feet[step.side] = step.pose
    cost = float(result.tree.cost[result.vertices[-1]]) if result.ok else float("nan")
    return {"ok": result.ok, "steps": len(result.footsteps), "cost": cost,
            "turning_rad": turning, "reversals": reversals,
            "ms": result.stats.time_ms, "capped": result.stats.capped}


def compare(sc: Scenario, config: PlannerConfig, capability: Capability | None,
            seeds: int, against: PlannerConfig | None = None) -> dict:
    """A* (weight 1) and the anytime planner (``seeds`` seeds) on one scenario's ground truth,
    both within the capability; the anytime planner with ``against`` too, if given."""
    planner = Planner(sc.rasterise(), config, capability)
    start = planner.start_stance(*sc.start)
    goal = Goal(*sc.goal_position, sc.goal_radius)
    yaw0 = _support_yaw(start)
    wall, cpu = time.perf_counter(), time.thread_time()
    planner.cost_to_go(goal, yaw0, lattice=True)  # cached: the plans below reuse it
    build = {"wall_ms": 1e3 * (time.perf_counter() - wall),
             "cpu_ms": 1e3 * (time.thread_time() - cpu)}
    astar = planner.plan(start, goal, algorithm="astar")
    plans = [planner.plan(start, goal, seed=seed, algorithm="anytime") for seed in range(seeds)]
    quiet = plans[0]
    anytime = [walk_figures(plan) for plan in plans]
    first = [walk_figures(planner.plan(start, goal, seed=seed, algorithm="rrt"))
             for seed in range(seeds)]
    other: list[dict] = []
    if against is not None:  # the same map, so the same (cached) heuristic tables
        planner.config = against
        other = [walk_figures(planner.plan(start, goal, seed=seed, algorithm="anytime"))
                 for seed in range(seeds)]
        planner.config = config
    return {"astar": walk_figures(astar), "astar_expansions": astar.stats.iterations,
            "heuristic_build": build, "anytime_footsteps": _footsteps_of(quiet),
            "astar_lower_bound": astar.stats.lower_bound, "anytime": anytime, "rrt": first,
            "against": other}


def _median(rows: list[dict], key: str) -> float:
    values = [r[key] for r in rows if r["ok"]]
    return float(np.median(values)) if values else float("nan")


def generated(count: int) -> list[Scenario]:
    """``count`` generated scenarios, cycling through :data:`GENERATED_FAMILIES`."""
    from robot_sim.scenario_gen import generate, reachability_config

    check = reachability_config(PlannerConfig())
    out = []
    for k in range(count):
        family = GENERATED_FAMILIES[k % len(GENERATED_FAMILIES)]
        made = generate(family, np.random.default_rng(GENERATED_SEED + k), check,
                        name=f"gen-{k:02d}-{family}")
        out.append(made.scenario if made.scenario is not None else made.terrain)
    return out


COLD_SCRIPT = """
import sys, time, json
t0 = time.perf_counter()
from protocol.scenario import load_scenario
from runtime.planning import Goal, Planner
from runtime.planning.warmup import warm_up_planner
from runtime.planning.config import load_planning
setup = load_planning(sys.argv[1], list(sys.argv[3:]))
config = setup.config
warm_up_planner(config, capability=setup.capability)
ready = time.perf_counter()
sc = load_scenario(sys.argv[2])
planner = Planner(sc.rasterise(), config, setup.capability)
result = planner.plan(planner.start_stance(*sc.start), Goal(*sc.goal_position, sc.goal_radius))
done = time.perf_counter()
print(json.dumps({"warm_up_s": ready - t0, "first_plan_ms": 1e3 * (done - ready),
                  "plan_time_ms": result.stats.time_ms, "ok": result.ok}))
"""


def first_plan_cold() -> dict | None:
    """Warm-up and first plan in a fresh process with an empty numba cache."""
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        try:
            out = subprocess.run([sys.executable, "-c", COLD_SCRIPT, str(SHIPPED),
                                  str(SCENARIOS / "obstacle-avoidance.toml"), *EXACT_MAP],
                                 check=True, capture_output=True, text=True, timeout=900,
                                 env=env, cwd=ROOT)
            return json.loads(out.stdout.strip().splitlines()[-1])
        except (subprocess.SubprocessError, OSError, ValueError) as exc:
            print(f"(no cold start figure: {exc})", file=sys.stderr)
            return None


def _against_figures(table: dict, names: list[str], overrides: list[str]) -> dict:
    """The ``--against`` configuration's cost ratios and times (JSON keys ``against_*``)."""
    ratios = [table[n]["against_ratio"] for n in names if math.isfinite(table[n]["against_ratio"])]
    planned = [x for n in names for x in table[n]["against"] if x["ok"]]
    return {"against": overrides,
            "against_anytime_cost_vs_astar": float(np.mean(ratios)) if ratios else None,
            "against_anytime_cost_vs_astar_max": float(np.max(ratios)) if ratios else None,
            "against_anytime_median_ms": (float(np.median([x["ms"] for x in planned]))
                                          if planned else None)}


def _baseline_figures(rev: str, base: dict) -> dict:
    """The baseline revision's heuristic build times (JSON keys ``baseline_*``)."""
    wall = [b["wall_ms"] for b in base.values()]
    cpu = [b["cpu_ms"] for b in base.values()]
    return {"baseline": rev,
            "baseline_heuristic_build_ms_median": float(np.median(wall)),
            "baseline_heuristic_build_ms_max": float(np.max(wall)),
            "baseline_heuristic_build_cpu_ms_median": float(np.median(cpu)),
            "baseline_heuristic_build_cpu_ms_max": float(np.max(cpu))}


def _hog_figures(hog: dict) -> dict:
    """Plans under the CPU hog against the quiet ones (JSON keys ``*_under_cpu_hog``)."""
    return {"plans_under_cpu_hog": len(hog),
            "plans_equal_under_cpu_hog": int(sum(h["equal"] for h in hog.values())),
            "plans_capped_under_cpu_hog": int(sum(h["capped"] for h in hog.values())),
            "plan_ms_max_under_cpu_hog": float(max(h["ms"] for h in hog.values())),
            "plan_ms_max_quiet": float(max(h["quiet_ms"] for h in hog.values()))}


def main() -> int:
    """Run the benchmark; the last line is one JSON object."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true",
                        help="10 RRT seeds, 1 anytime seed, 4 generated maps")
    parser.add_argument("--baseline", metavar="REV",
                        help="also build the heuristic tables of part 2's maps with the code "
                             "of git revision REV (side by side, same run)")
    parser.add_argument("--no-hog", action="store_true",
                        help="skip planning every map again under a CPU hog")
    parser.add_argument("--against", action="append", default=[], metavar="KEY=VALUE",
                        help="also plan part 2 with the shipped config changed so "
                             "(planner.toml keys, e.g. anytime.reuse=restart); repeatable")
    args = parser.parse_args()
    seeds = 10 if args.quick else 50
    any_seeds = 1 if args.quick else 3
    n_generated = 4 if args.quick else 12

    # 1. Algorithm 1 beside Table 5.1
    rows: dict[str, dict] = {}
    default = PlannerConfig()
    for path in sorted(SCENARIOS.glob("*.toml")):
        sc = load_scenario(path)
        rows[sc.name] = run_rrt(sc, sc.rasterise(), default, seeds)
    climb_path = SCENARIOS / "stair-climbing-unknown.toml"
    climb = load_scenario(climb_path)
    noisy_config = load_config(PlannerConfig, None, DEPTH_TOLERANCE)
    depth = depth_map(climb_path)
    if depth is not None:
        rows["depth map"] = run_rrt(climb, depth, noisy_config, seeds)
    rows["truth + 2 mm noise"] = run_rrt(climb, noisy(climb.rasterise(), 0.002), noisy_config,
                                         seeds)
    print(f"RRT footstep planner (Algorithm 1), default configuration, {seeds} seeds per "
          "scenario")
    print(f"{'scenario':28s} {'success':>7s} {'median':>8s} {'p90':>8s} {'tree':>6s} "
          f"{'steps':>6s} {'prep':>6s}   thesis (steps, tree, ms)")
    for name, r in rows.items():
        thesis = THESIS.get(name)
        ref = f"   {thesis[0]}, {thesis[1]}, {thesis[2]:.0f} ms" if thesis else ""
        print(f"{name:28s} {100 * r['success']:6.0f}% {r['median_ms']:6.1f}ms "
              f"{r['p90_ms']:6.1f}ms {r['tree']:6.0f} {r['steps']:6.0f} "
              f"{r['prep_ms']:4.1f}ms{ref}")

    # 2. the shipped planner against A*
    astar_limit = ASTAR_EXPANSIONS[0 if args.quick else 1]
    setup = load_planning(SHIPPED, [*EXACT_MAP, f"astar.max_expansions={astar_limit}"])
    config = setup.config
    against = (load_planning(SHIPPED, [*EXACT_MAP, f"astar.max_expansions={astar_limit}",
                                       *args.against]).config if args.against else None)
    worlds = [load_scenario(p) for p in sorted(SCENARIOS.glob("*.toml"))]
    worlds += generated(n_generated)
    print(f"\nShipped planner ({config.algorithm}, catalogue {config.catalogue.preset}, "
          f"capability {config.capability}, "
          f"{config.rrt.i_max} iterations + {config.anytime.expansions} expansions) vs A* "
          f"(weight 1, <= {astar_limit} expansions); median over {any_seeds} seed(s); "
          "turn = total turning [rad], rev = reversals")
    print(f"{'scenario':30s} {'A* steps':>8s} {'cost':>6s} {'turn':>5s} {'rev':>3s} {'ms':>6s} | "
          f"{'any steps':>9s} {'cost':>6s} {'turn':>5s} {'rev':>3s} {'ms':>6s} {'ratio':>5s} | "
          f"{'RRT steps':>9s} {'turn':>5s} {'rev':>3s}"
          + (f" | {'against':>7s} {'ms':>6s}" if against is not None else ""))
    table = {}
    warm = Planner(worlds[0].rasterise(), config, setup.capability)  # the heuristic's kernels
    warm.cost_to_go(Goal(*worlds[0].goal_position, worlds[0].goal_radius),  # loaded before
                    _support_yaw(warm.start_stance(*worlds[0].start)))  # any build is timed
    for sc in worlds:
        r = compare(sc, config, setup.capability, any_seeds, against)
        table[sc.name] = r
        a, any_rows, rrt_rows = r["astar"], r["anytime"], r["rrt"]
        # A* unfinished: its lowest open f bounds the optimum from below, so the ratio to
        # that bound is an upper bound on the ratio to the optimum ("<=")
        reference = a["cost"] if a["ok"] else r["astar_lower_bound"]
        ratio = (_median(any_rows, "cost") / reference if reference > 0.0 else float("nan"))
        r["cost_ratio"] = ratio
        r["against_ratio"] = (_median(r["against"], "cost") / reference
                              if r["against"] and reference > 0.0 else float("nan"))
        against_text = (f" | {r['against_ratio']:7.2f} {_median(r['against'], 'ms'):6.0f}"
                        if against is not None else "")
        r["steps_ratio"] = _median(any_rows, "steps") / a["steps"] if a["ok"] else float("nan")
        astar_text = (f"{a['steps']:8d} {a['cost']:6.1f} {a['turning_rad']:5.1f} "
                      f"{a['reversals']:3d} {a['ms']:6.0f}" if a["ok"]
                      else f"{'unfinished, cost >= ' + format(reference, '.1f'):>32s}")
        capped = " (capped)" if any(x["capped"] for x in any_rows) else ""
        print(f"{sc.name[:30]:30s} {astar_text} | {_median(any_rows, 'steps'):9.0f} "
              f"{_median(any_rows, 'cost'):6.1f} {_median(any_rows, 'turning_rad'):5.1f} "
              f"{_median(any_rows, 'reversals'):3.0f} {_median(any_rows, 'ms'):6.0f} "
              f"{'<=' if not a['ok'] and math.isfinite(ratio) else '  '}{ratio:4.2f} | "
              f"{_median(rrt_rows, 'steps'):9.0f} "
              f"{_median(rrt_rows, 'turning_rad'):5.1f} {_median(rrt_rows, 'reversals'):3.0f}"
              f"{against_text}{capped}")

    # 3. cold start
    cold = first_plan_cold()
    if cold is not None:
        print(f"\nFresh process, empty numba cache: warm-up {cold['warm_up_s']:.1f} s, then the "
              f"first plan (obstacle-avoidance) {cold['first_plan_ms']:.0f} ms")

    # 4. the heuristic tables, against the baseline revision's
    builds = {n: table[n]["heuristic_build"] for n in table}
    base = (baseline_builds(args.baseline, worlds, config,
                            [*EXACT_MAP, f"astar.max_expansions={astar_limit}"])
            if args.baseline else None)
    print("\nHeuristic tables (lattice and per-foot bounds) per map [ms], wall / CPU"
          + (f"; baseline = {args.baseline}" if base else ""))
    for name, b in builds.items():
        old = (f"   baseline {base[name]['wall_ms']:6.0f} / {base[name]['cpu_ms']:6.0f}"
               if base and name in base else "")
        print(f"{name[:30]:30s} {b['wall_ms']:6.0f} / {b['cpu_ms']:6.0f}{old}")

    # 5. the same plans under a CPU hog
    hog = None if args.no_hog else plans_under_cpu_hog(worlds, config, setup.capability, table)
    if hog is not None:
        print(f"\nUnder a CPU hog ({os.cpu_count()} busy processes): seed 0 planned again")
        for name, h in hog.items():
            print(f"{name[:30]:30s} {'same plan' if h['equal'] else 'DIFFERENT'}  "
                  f"{h['ms']:6.0f} ms (quiet {h['quiet_ms']:6.0f})"
                  + (" (capped)" if h["capped"] else ""))

    def ratios(key: str, names: list[str]) -> list[float]:
        return [table[n][key] for n in names if math.isfinite(table[n][key])]

    thesis_names = [sc.name for sc in worlds if not sc.name.startswith("gen-")]
    generated_names = [sc.name for sc in worlds if sc.name.startswith("gen-")]
    all_names = thesis_names + generated_names
    cost_ratios = ratios("cost_ratio", all_names)
    steps_ratios = ratios("steps_ratio", all_names)
    generated_ratios = ratios("cost_ratio", generated_names)
    planned = [x for n in all_names for x in table[n]["anytime"] if x["ok"]]
    figures = {
        "obstacle_avoidance_median_ms": rows["obstacle-avoidance"]["median_ms"],
        "obstacle_avoidance_p90_ms": rows["obstacle-avoidance"]["p90_ms"],
        "noisy_map_median_ms": rows.get("depth map", rows["truth + 2 mm noise"])["median_ms"],
        "noise_2mm_median_ms": rows["truth + 2 mm noise"]["median_ms"],
        "success_rate": float(np.mean([r["success"] for r in rows.values()])),
        "anytime_steps_vs_optimal_500ms": float(np.mean(steps_ratios)) if steps_ratios else None,
        "anytime_cost_vs_astar": float(np.mean(cost_ratios)) if cost_ratios else None,
        "anytime_cost_vs_astar_max": float(np.max(cost_ratios)) if cost_ratios else None,
        "obstacle_avoidance_anytime_cost_vs_astar": table["obstacle-avoidance"]["cost_ratio"],
        "generated_anytime_cost_vs_astar_max": (float(np.max(generated_ratios))
                                                if generated_ratios else None),
        "anytime_success_rate": float(np.mean([x["ok"] for n in all_names
                                               for x in table[n]["anytime"]])),
        "anytime_median_ms": float(np.median([x["ms"] for x in planned])) if planned else None,
        "anytime_capped_plans": int(sum(x["capped"] for n in all_names
                                        for x in table[n]["anytime"])),
        "anytime_turning_rad_per_step": (float(np.mean([x["turning_rad"] / max(1, x["steps"])
                                                        for x in planned])) if planned else None),
        "anytime_reversals_per_plan": (float(np.mean([x["reversals"] for x in planned]))
                                       if planned else None),
        "first_plan_cold_ms": cold["first_plan_ms"] if cold is not None else None,
        "warm_up_cold_s": cold["warm_up_s"] if cold is not None else None,
        "astar_unfinished": [n for n in all_names if not table[n]["astar"]["ok"]],
        "heuristic_build_ms_median": float(np.median([b["wall_ms"] for b in builds.values()])),
        "heuristic_build_ms_max": float(np.max([b["wall_ms"] for b in builds.values()])),
        "heuristic_build_cpu_ms_median": float(np.median([b["cpu_ms"]
                                                          for b in builds.values()])),
        "heuristic_build_cpu_ms_max": float(np.max([b["cpu_ms"] for b in builds.values()])),
        **(_baseline_figures(args.baseline, base) if base else {}),
        **(_hog_figures(hog) if hog is not None else {}),
        **(_against_figures(table, all_names, args.against) if against is not None else {}),
        "scenarios": len(all_names),
        "seeds": seeds,
    }
    print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
