"""The fault benchmark's load phase: the gait's deadlines while the rest of the stack works.

The robot walks back and forth (plans sent to its gait daemon), depth at 30 fps
(VGA, live clock) fused by the planner, the Rerun bridge recording everything,
a second planner daemon planning back to back: the robot's missed deadlines
(periods whose command came late or never, from the simulator's counters) and
the gait's tick times. :func:`load_runs` runs it in each scheduling
configuration; :func:`alternate_configurations` switches them on one running
stack. ``bench/faults.py --phases load`` reports the figures.
"""

from __future__ import annotations

import os
import sys
import threading
import time
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]  # bench/support/ -> the checkout
sys.path.insert(0, str(ROOT))  # the fault harness lives beside the tests that use it

import numpy as np  # noqa: E402

from protocol import ExecutionState, FootstepPlan, Heartbeat, Keys  # noqa: E402
from protocol import Goal as GoalMessage  # noqa: E402
from runtime.bus import Bus  # noqa: E402
from runtime.service import BusConfig, open_session  # noqa: E402
from runtime.supervisor.scheduling import ProcessScheduling  # noqa: E402
from tests.reliability.bad_plans import plan_from  # noqa: E402
from tests.reliability.harness import (  # noqa: E402
    DaemonProcess,
    free_port,
    gait_args,
    planner_args,
    sim_args,
    viz_args,
    wait_until,
)
from tests.reliability.walking_stack import FLAT_WALK  # noqa: E402

from .fault_log import crashed, log  # noqa: E402

AB_CONFIGS = ("inherited", "units", "units-slice", "fifo")
AB_SLICE_US = 300  # [us] "units-slice": the gait and simulator ask for this slice
AB_FIFO_PRIORITY = 50  # "fifo": the gait's and simulator's threads under SCHED_FIFO (root)
ROBOT_SIDE = ("sim", "gait")


def _walk_on(stop: threading.Event, gait_states: list[Any], statuses: list[Any],
             plans_pub: Any, walked: list[str]) -> None:
    """Walk plans back and forth until ``stop``; each end's state goes to ``walked``."""
    from protocol import ExecutionState

    i = 0
    while not stop.is_set():
        state = gait_states[-1]
        target = (0.5, 0.0) if i % 2 == 0 else (0.05, 0.0)
        plan = plan_from(np.asarray(state.left_foot), np.asarray(state.right_foot),
                         target=target, plan_id=f"ab-{i}")
        plans_pub.put(plan)
        deadline = time.monotonic() + 60.0
        end = None
        while time.monotonic() < deadline and end is None and not stop.is_set():
            end = next((s for s in statuses if s.plan_id == plan.plan_id and s.state in (
                ExecutionState.DONE, ExecutionState.FAILED, ExecutionState.STOPPED,
                ExecutionState.FALLEN)), None)
            time.sleep(0.1)
        walked.append("no end" if end is None else end.state.value)
        if end is not None and end.state == ExecutionState.FALLEN:
            return
        i += 1
        time.sleep(0.5)


def alternate_configurations(children: dict[str, DaemonProcess], args: dict[str, list[str]],
                             beats: dict[str, Heartbeat], statuses: list[Any],
                             gait_states: list[Any], plans_pub: Any, configs: Sequence[str],
                             segment_s: float, rounds: int) -> dict[str, Any]:
    """The configurations in turn on the running daemons while the robot walks on.

    ``inherited``: every daemon at the bench's scheduling; ``units``: each as its unit file
    asks (the planners and viz yield); ``units-slice``: the same, and the simulator and gait
    ask for a 300 us scheduler slice (``$STAIRS_SCHED_SLICE_US``, no privileges needed);
    ``fifo``: units, and the simulator's and gait's threads under SCHED_FIFO 50 (needs
    privileges: what a robot would do).
    """
    from runtime.launch import unit_environment, unit_scheduling
    from runtime.supervisor.scheduling import SLICE_ENV
    from tests.reliability.scheduling_switch import apply_running, can_switch

    if not can_switch():
        raise RuntimeError("switching configurations needs root (to lower a niceness again)")
    base_nice = os.getpriority(os.PRIO_PROCESS, 0)
    stop = threading.Event()
    walked: list[str] = []
    walker = threading.Thread(target=_walk_on, args=(stop, gait_states, statuses, plans_pub,
                                                     walked), daemon=True)
    walker.start()
    sums: dict[str, Counter[str]] = {c: Counter() for c in configs}
    p99s: dict[str, list[float]] = {c: [] for c in configs}
    loads: dict[str, list[float]] = {c: [] for c in configs}
    try:
        for repeat in range(rounds):
            for config in configs if repeat % 2 == 0 else configs[::-1]:
                for name, child in children.items():
                    own = unit_scheduling(args[name])
                    slice_us = int(unit_environment(args[name]).get(SLICE_ENV, 0))
                    if config == "units-slice" and name in ROBOT_SIDE:
                        slice_us = AB_SLICE_US
                    apply_running(child.proc.pid,
                                  ProcessScheduling() if config == "inherited" else own,
                                  base_nice, slice_us,
                                  AB_FIFO_PRIORITY if config == "fifo" and name in ROBOT_SIDE
                                  else 0)
                time.sleep(1.5)  # a heartbeat sent under this configuration
                gait0, sim0 = dict(beats["gait"].counters), dict(beats["sim"].counters)
                time.sleep(segment_s)
                gait1, sim1 = dict(beats["gait"].counters), dict(beats["sim"].counters)
                late = ("commands_late", "periods_missing")
                deltas = {"misses": sum(int(sim1.get(k, 0)) - int(sim0.get(k, 0)) for k in late),
                          "periods": int(sim1.get("ticks", 0)) - int(sim0.get("ticks", 0)),
                          "ticks_over": int(gait1.get("overruns", 0))
                          - int(gait0.get("overruns", 0)),
                          "ticks": int(gait1.get("ticks", 0)) - int(gait0.get("ticks", 0))}
                sums[config].update(deltas)
                p99s[config].append(gait1.get("tick_us_p99", 0) / 1e3)
                loads[config].append(round(os.getloadavg()[0], 1))
                log(f"load a/b {config} (round {repeat + 1}): {deltas}, tick p99 "
                    f"{p99s[config][-1]:.1f} ms, load average {loads[config][-1]}")
    finally:
        stop.set()
        walker.join(70.0)
    out: dict[str, Any] = {"ab_walks": len(walked), "ab_walks_done": walked.count("done"),
                           "ab_walks_fallen": walked.count("fallen"),
                           "ab_segment_s": segment_s, "ab_rounds": rounds}
    for config in configs:
        key = config.replace("-", "_")
        out.update({f"ab_{key}_deadline_misses": sums[config]["misses"],
                    f"ab_{key}_robot_periods": sums[config]["periods"],
                    f"ab_{key}_ticks_over_period": sums[config]["ticks_over"],
                    f"ab_{key}_ticks": sums[config]["ticks"],
                    f"ab_{key}_tick_p99_max_ms": round(max(p99s[config]), 2),
                    f"ab_{key}_load_average_1min": loads[config]})
    return out


def load_phase(out: Path, walks: int, rt_priority: int = 0,
               unit_scheduling: bool = True, loaded: bool = True,
               alternate: Sequence[str] = (), segment_s: float = 10.0,
               rounds: int = 3) -> dict[str, Any]:
    """The gait's ticks while depth is fused at 30 fps, a planner plans back to back, viz records.

    A deadline missed is the robot's: a period whose JointCommand arrived after the
    simulator needed it (its paced clock waited past the period's due time: ``commands_late``)
    or never came within the wait (``periods_missing``), from the simulator's own counters;
    the gait's ticks longer than its 10 ms period are reported beside it
    (``gait_ticks_over_period_under_load``: a tick's wall time, the CPU waited for included).

    ``rt_priority`` (1-99): the gait daemon runs under SCHED_FIFO at that priority
    (``$STAIRS_RT_PRIORITY``, runtime.service), as a robot runs its control loop; 0: normal
    scheduling. ``unit_scheduling``: each daemon with its unit file's ``Nice=``,
    ``CPUWeight=``, ``CPUSchedulingPolicy=`` (the planner and viz yield, as shipped); False:
    all with the scheduling the bench inherited (before). ``loaded`` False: the robot alone
    (simulator without camera, gait), the same walks: what the chain itself misses.

    ``alternate`` (configurations of :data:`AB_CONFIGS`): one stack, started with the
    inherited scheduling, walks back and forth without pause while the configurations
    take turns on the running daemons every ``segment_s`` [s], ``rounds`` times
    (tests/reliability/scheduling_switch.py; needs root to switch back): each
    configuration meets the same load from the rest of the host. Figures ``ab_*``.

    The robot walks plans sent straight to its gait daemon (the shipped planner's, on the
    flat floor, from where its feet are), back and forth. The planner daemon fuses the
    camera's depth frames meanwhile (it takes no goal while a plan executes), and a
    second planner daemon (robot name ``load``, the same map as a file) is given goals
    back to back: the planning load of the off-board PC, here on the same two cores.
    """
    from protocol import ExecutionStatus, GaitState, Support
    from protocol.mapfile import save_map
    from protocol.scenario import load_scenario
    from runtime.client import send_goal

    scenario = load_scenario(FLAT_WALK)
    out.mkdir(parents=True, exist_ok=True)
    save_map(out / "map.npz", scenario.rasterise())
    names = ("sim", "gait", "planner", "viz", "planner2") if loaded else ("sim", "gait")
    ports = {name: free_port() for name in names}
    args = {"sim": sim_args(FLAT_WALK, camera=loaded),
            "gait": gait_args(scenario.start_midpoint()),
            "planner": planner_args(None, ["--set", "min_frames=10"]),
            "viz": viz_args(str(out / "load.rrd")),
            "planner2": planner_args(str(out / "map.npz"), [
                "--set", "bus.robot=load", "--set", "ack_timeout_s=0.1"])}
    env = {"gait": {"STAIRS_RT_PRIORITY": str(rt_priority)}} if rt_priority else {}
    inherited = None if unit_scheduling and not alternate else ProcessScheduling()
    children = {name: DaemonProcess(name, args[name], port, out,
                                    [p for n, p in ports.items() if n != name],
                                    env=env.get(name), scheduling=inherited)
                for name, port in ports.items()}
    session = None
    loader: threading.Thread | None = None
    stop = threading.Event()
    try:
        for child in children.values():
            child.wait_ready(240)
        session = open_session(BusConfig(connect=tuple(f"tcp/127.0.0.1:{p}"
                                                       for p in ports.values())))
        keys, load_keys = Keys("nao"), Keys("load")
        beats: dict[str, Heartbeat] = {}
        frames: list[float] = []
        statuses: list[ExecutionStatus] = []
        gait_states: list[GaitState] = []
        bus = Bus(session, keys, "load")
        bus.subscribe(keys.heartbeats, Heartbeat, lambda _e, h: beats.__setitem__(h.sender, h))
        bus.subscribe(keys.execution_status, ExecutionStatus, lambda _e, s: statuses.append(s))
        bus.subscribe(keys.gait_state, GaitState, lambda _e, g: gait_states.append(g))
        session.declare_subscriber(keys.depth, lambda _s: frames.append(time.monotonic()))
        load_bus = Bus(session, load_keys, "load")
        load_beats: list[Heartbeat] = []
        load_bus.subscribe(load_keys.heartbeat("planner"), Heartbeat,
                           lambda _e, h: load_beats.append(h))
        feet = load_bus.publisher(load_keys.gait_state, GaitState)

        def second_planner_load() -> None:  # its robot stands; goals back to back
            while not stop.is_set():
                feet.put(GaitState(tick=1, support=Support.DOUBLE, com=np.array([0, 0, 0.22]),
                                   zmp=np.zeros(3), left_foot=np.array([0, 0.055, 0, 0.0]),
                                   right_foot=np.array([0, -0.055, 0, 0.0])))
                try:
                    send_goal(session, load_keys, GoalMessage(x=0.9, y=0.0, radius=0.1), 10.0)
                except Exception:  # the session closed at the end
                    return

        awaited = {"gait", "planner", "sim"} if loaded else {"gait", "sim"}
        wait_until(lambda: awaited <= set(beats) and gait_states, 20, "heartbeats")
        time.sleep(2.0)
        if loaded:
            loader = threading.Thread(target=second_planner_load, daemon=True)
            loader.start()
        time.sleep(2.0)
        before = dict(beats["gait"].counters)
        robot_before = dict(beats["sim"].counters)
        load_before = os.getloadavg()[0]
        plans_before = load_beats[-1].counters.get("plans", 0) if load_beats else 0
        plans_pub = bus.publisher(keys.plan, FootstepPlan)
        time.sleep(0.3)  # the gait hears of the new publisher
        started = time.monotonic()
        p99s: list[int] = []
        done = falls = 0
        if alternate:
            return alternate_configurations(children, args, beats, statuses, gait_states,
                                            plans_pub, alternate, segment_s, rounds)
        for i in range(walks):
            state = gait_states[-1]
            target = (0.5, 0.0) if i % 2 == 0 else (0.05, 0.0)
            plan = plan_from(np.asarray(state.left_foot), np.asarray(state.right_foot),
                             target=target, plan_id=f"load-{i}")
            plans_pub.put(plan)
            end = None
            deadline = time.monotonic() + 60.0
            while time.monotonic() < deadline and end is None:
                ends = [s for s in statuses if s.plan_id == plan.plan_id and s.state in (
                    ExecutionState.DONE, ExecutionState.FAILED, ExecutionState.STOPPED,
                    ExecutionState.FALLEN)]
                end = ends[0] if ends else None
                p99s.append(beats["gait"].counters.get("tick_us_p99", 0))
                time.sleep(0.5)
            done += end is not None and end.state == ExecutionState.DONE
            log(f"load walk {i + 1}/{walks} to x = {target[0]}: {len(plan.footsteps)} steps, "
                f"{end.state.value if end else 'no end'}")
            if end is not None and end.state == ExecutionState.FALLEN:
                falls += 1
                break  # the simulator stops stepping after a fall
        elapsed = time.monotonic() - started
        time.sleep(1.2)
        after = beats["gait"].counters
        robot_after = beats["sim"].counters

        def robot(key: str) -> int:
            return int(robot_after.get(key, 0)) - int(robot_before.get(key, 0))

        recent = [t for t in frames if t > started]
        planner = beats["planner"].counters if "planner" in beats else {}
        sections = {f"robot_{name}_ms_per_period": round(
            robot(f"time_us.{name}") / max(1, robot("ticks")) / 1e3, 2)
            for name in ("physics", "camera", "publish_state", "wait")}
        plans_after = load_beats[-1].counters.get("plans", 0) if load_beats else 0
        return {
            "gait_deadline_misses_under_load": robot("commands_late") + robot("periods_missing"),
            "robot_periods_under_load": robot("ticks"),
            "robot_commands_late_under_load": robot("commands_late"),
            "robot_periods_missing_under_load": robot("periods_missing"),
            "robot_own_overruns_under_load": robot("overruns"),
            "robot_command_late_max_ms": round(robot_after.get("command_late_max_us", 0) / 1e3, 1),
            "robot_real_time_factor": robot_after.get("real_time_factor_permille", 0) / 1e3,
            "gait_ticks_over_period_under_load": (after.get("overruns", 0)
                                                  - before.get("overruns", 0)),
            "gait_ticks_under_load": after.get("ticks", 0) - before.get("ticks", 0),
            "gait_tick_p99_under_load_ms": round(max(p99s or [0]) / 1e3, 2),
            "gait_tick_max_under_load_ms": round(after.get("tick_us_max", 0) / 1e3, 2),
            "load_walks_done": done,
            "load_falls": falls,
            "load_walks": walks,
            "load_depth_fps": round(len(recent) / elapsed, 1),
            "load_frames_fused": planner.get("frames_fused", 0),
            "load_planner_frames_skipped": planner.get("frames_skipped", 0),
            "load_back_to_back_plans": plans_after - plans_before,
            "load_seconds": round(elapsed, 1),
            "load_gait_rt_priority": rt_priority,
            "load_unit_scheduling": unit_scheduling,
            "load_extras": loaded,
            **sections,
            "load_average_1min": [round(load_before, 2), round(os.getloadavg()[0], 2)],
            "load_crashed": crashed(children),
        }
    finally:
        stop.set()
        if loader is not None:
            loader.join(12.0)
        if session is not None:
            session.close()
        for child in children.values():
            child.stop()
            child.close()


# the load phase's configurations: key prefix, what it runs
LOAD_CONFIGS = {"inherited": "before_", "units": "", "alone": "alone_"}
LOAD_SUMMED = ("gait_deadline_misses_under_load", "robot_periods_under_load",
               "robot_commands_late_under_load", "robot_periods_missing_under_load",
               "robot_own_overruns_under_load", "gait_ticks_over_period_under_load",
               "gait_ticks_under_load", "load_walks_done", "load_falls", "load_walks",
               "load_back_to_back_plans", "load_frames_fused", "load_seconds")
LOAD_MAXED = ("gait_tick_p99_under_load_ms", "gait_tick_max_under_load_ms",
              "robot_command_late_max_ms")


def load_runs(out: Path, configs: list[str], repeats: int, walks: int,
              rt_priority: int) -> dict[str, Any]:
    """The load phase in each configuration, ``repeats`` times, the order reversed each time.

    ``inherited`` (figures ``before_*``): every daemon with the bench's own scheduling;
    ``units`` (the main figures): each with its unit file's (the planner and viz yield,
    the gait and simulator ask for a short scheduler slice); ``alone`` (``alone_*``): the
    simulator and gait only, the same walks. Counts are summed over the repeats, p99 and
    maxima are the largest, and every run is listed (``load_runs``) with the load
    average (1 min) at its start and end: other work on the host changes between runs.
    """
    figures: dict[str, Any] = {"load_crashed": [], "load_runs": []}
    for repeat in range(repeats):
        for config in configs if repeat % 2 == 0 else configs[::-1]:
            log(f"load ({config}, run {repeat + 1} of {repeats}): depth 30 fps, viz, "
                f"back-to-back plans, walks" if config != "alone" else
                f"load ({config}, run {repeat + 1} of {repeats}): simulator and gait only")
            run = load_phase(out / f"load-{config}-{repeat}", walks=walks,
                             rt_priority=rt_priority, unit_scheduling=config != "inherited",
                             loaded=config != "alone")
            prefix = LOAD_CONFIGS[config]
            figures["load_crashed"] += run.pop("load_crashed")
            figures["load_runs"].append(
                f"{config}: {run['gait_deadline_misses_under_load']} of "
                f"{run['robot_periods_under_load']} periods late or missing, ticks over 10 ms "
                f"{run['gait_ticks_over_period_under_load']} of {run['gait_ticks_under_load']}, "
                f"tick p99 {run['gait_tick_p99_under_load_ms']} max "
                f"{run['gait_tick_max_under_load_ms']} ms, load average "
                f"{run['load_average_1min']}")
            log(figures["load_runs"][-1])
            for key, value in run.items():
                name = prefix + key
                if key in LOAD_SUMMED and name in figures:
                    figures[name] += value
                elif key in LOAD_MAXED and name in figures:
                    known = [v for v in (figures[name], value) if v is not None]
                    figures[name] = max(known) if known else None
                elif key == "load_average_1min":
                    figures.setdefault(name, []).append(value)
                else:
                    figures[name] = value
    return figures
