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
figures in summary.json; ``bench/support/robustness_verdict.py``; the runs themselves:
``bench/support/robustness_runs.py``). A failed run counts once, under the first kind that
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
import json
import math
import shutil
import statistics
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the project packages (protocol shadowed: bench/protocol.py)

from bench.support.robustness_runs import CONFIG, run_live, run_lockstep  # noqa: E402
from bench.support.robustness_verdict import KINDS, Run  # noqa: E402
from protocol.errors import InputError  # noqa: E402
from protocol.scenario import load_scenario  # noqa: E402
from robot_sim.commands.scenario import (  # noqa: E402
    check_capability,
    check_config,
    generate_scenario,
    write_generated,
)
from robot_sim.scenario_run import daemon_overrides  # noqa: E402

# the names the representative runs (tests/integration/test_robustness_representative.py) use
__all__ = ["DEFAULT_SCENARIO", "Run", "main", "run_live", "run_lockstep"]

DEFAULT_SCENARIO = CONFIG / "scenarios" / "stair-climbing-unknown.toml"
FAMILIES = ("stairs-up", "stairs-up-down", "platforms", "mixed")
TILED = {"mixed": "mixed-tiled"}  # the same worlds without overlapping patches
THESIS_SEEDS = (0, 1, 2)


def _progress(done: int, total: int, run: Run) -> None:
    """One line per finished run."""
    s = run.summary
    print(f"[{done}/{total}] {run.set:9s} {run.name:32s} "
          f"{'ok' if run.ok else run.kind:15s} steps {s.get('steps_executed', 0)}/"
          f"{s.get('steps_planned', 0)} wall {float(s.get('wall_time_s', 0)):.0f} s",
          flush=True)


def _reset(directory: Path) -> None:
    if directory.exists():
        shutil.rmtree(directory)
    directory.mkdir(parents=True)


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
