"""Benchmark: faults survived and bad input refused, with figures (issue 12).

Every daemon runs as a child process on a private loopback mesh, as systemd
would run it; the simulator's referee (ground truth) judges falls. Phases:

1. fuzz: random and mutated messages on every key a daemon subscribes to
   (planner: depth, gait state, execution status, plan ack; gait: robot
   state, plan, cancel; sim: joint command) and as queries to the planner's
   goal queryable, round robin; then every daemon must still be running,
   each must have counted at least the refusals the protocol's own decoder
   predicts (``rejected_messages`` in its heartbeat), and the planner must
   still answer a goal;
2. infeasible plans sent straight to the gait daemon of a standing robot
   (step too high, out of the capability's reach, feet crossing, a start
   that is not where the feet are, a swing or timing the gait does not run,
   NaN, 10^4 footsteps): each must be refused with a reason, and the robot
   must not move (the gait's joint targets stay the standing ones);
3. planner killed (SIGKILL) at a random moment of a walk (live clock): the
   robot must finish the step in progress and stop in double support
   without falling; a restarted planner must then bring a new goal to its
   end;
4. load: the robot walking back and forth (plans sent to its gait daemon),
   depth at 30 fps (VGA, live clock) fused by the planner, the Rerun bridge
   recording everything, a second planner daemon planning back to back: the
   gait daemon's missed deadlines (ticks over its 10 ms period) and tick times;
5. access control (``bench/_access_trials.py``, the secured configs): four
   intruders (no credentials, a wrong password, a valid identity without
   permission, a certificate of another CA) send goals, plans, cancels, joint
   commands and messages on the state keys; what got through.

6. stalls (offline, pybullet): the walking controller goes quiet at moments
   spread over a flat walk and the 4 cm staircase; each later period runs on
   what the robot's driver makes of the silence (``robot_sim.command_loss``,
   the simulator daemon's): falls, and whether the robot stands on both feet
   within its stop time; against the driver holding the last targets;

7. link cut: the planner in one network namespace, the simulator and gait
   daemon in another (the shipped two-host lease, 3 s), the veth taken down
   mid-walk: the robot must stop in double support; back up, a new goal must
   complete (needs root and iproute2; skipped with the reason otherwise);

8. restart: the simulator stopped (SIGTERM) for 3 s under a standing stack and started
   again on the same port: nothing may crash, ``stairs status`` must name the silent
   simulator, a goal meanwhile must be refused with its reason, and afterwards the gait
   must follow the new robot and a goal walk to its end.

Usage: python bench/faults.py [--quick] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import tempfile
import threading
import time
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the fault harness lives beside the tests that use it

import msgpack  # noqa: E402
import numpy as np  # noqa: E402
import zenoh  # noqa: E402

from protocol import (  # noqa: E402
    ExecutionState,
    FootstepPlan,
    GoalReply,
    Heartbeat,
    JointCommand,
    Keys,
    PlanAck,
    RobotState,
)
from protocol import Goal as GoalMessage  # noqa: E402
from runtime.bus import Bus  # noqa: E402
from runtime.service import BusConfig, open_session  # noqa: E402
from runtime.supervisor.scheduling import ProcessScheduling  # noqa: E402
from tests.reliability.bad_plans import infeasible_plans, plan_from  # noqa: E402
from tests.reliability.fuzz import Fuzzer, expected_refusal, targets  # noqa: E402
from tests.reliability.harness import (  # noqa: E402
    DaemonProcess,
    free_port,
    gait_args,
    planner_args,
    sim_args,
    viz_args,
)
from tests.reliability.walking_stack import (  # noqa: E402
    FLAT_WALK,
    KillTrial,
    WalkingStack,
    planner_kill_trial,
    wait,
)


def crashed(children: dict[str, DaemonProcess]) -> list[str]:
    """Children that died on their own: a non-zero exit (0 is a clean stop, asked by a signal)."""
    out = []
    for name, child in children.items():
        code = child.proc.poll()
        if code is not None and code != 0:
            out.append(f"{name} (exit {code})")
        elif code == 0:
            log(f"{name} was stopped from outside (exit 0)")
    return out


def log(text: str) -> None:
    """One progress line on stderr (the table and the JSON go to stdout)."""
    print(f"[faults {time.strftime('%H:%M:%S')}] {text}", file=sys.stderr, flush=True)


# -- 1. fuzz ------------------------------------------------------------------------------


def fuzz_phase(out: Path, count: int, seed: int) -> dict[str, Any]:
    """``count`` fuzzed messages at the sim, gait and planner; what survived and was counted."""
    from protocol.mapfile import save_map
    from protocol.scenario import load_scenario

    save_map(out / "map.npz", load_scenario(FLAT_WALK).rasterise())
    ports = {name: free_port() for name in ("sim", "gait", "planner")}
    args = {"sim": sim_args(FLAT_WALK), "gait": gait_args(),
            "planner": planner_args(str(out / "map.npz"))}
    children = {name: DaemonProcess(name, args[name], port, out,
                                    [p for n, p in ports.items() if n != name])
                for name, port in ports.items()}
    session = None
    try:
        for child in children.values():
            child.wait_ready(240)
        session = open_session(BusConfig(connect=tuple(f"tcp/127.0.0.1:{p}"
                                                       for p in ports.values())))
        keys = Keys("nao")
        beats: dict[str, Heartbeat] = {}
        Bus(session, keys, "fuzz").subscribe(keys.heartbeats, Heartbeat,
                                             lambda _e, h: beats.__setitem__(h.sender, h))
        wait(lambda: set(beats) >= set(ports), 10, "every daemon's heartbeat")
        time.sleep(1.5)
        before = {name: beats[name].counters.get("rejected_messages", 0) for name in ports}
        publishers = {t.key: session.declare_publisher(
            t.key, congestion_control=zenoh.CongestionControl.BLOCK)
            for t in targets(keys) if not t.query}
        fuzzer = Fuzzer(seed)
        must_refuse: Counter[str] = Counter()
        sent: Counter[str] = Counter()
        kinds: Counter[str] = Counter()
        replies: list[Any] = []
        queries_sent = 0
        started = time.monotonic()
        for target, kind, payload in fuzzer.stream(targets(keys), count):
            kinds[str(kind)] += 1
            sent[target.daemon] += 1
            for name in target.counted_by(("planner", "gait", "sim")):
                must_refuse[name] += expected_refusal(target, payload)
            if target.query:
                queries_sent += 1
                session.get(target.key, replies.append, payload=payload, timeout=5.0)
            else:
                publishers[target.key].put(payload)
        sending_s = time.monotonic() - started
        log(f"fuzz: {count} messages sent in {sending_s:.1f} s; waiting for the counts")

        def counted() -> dict[str, int]:
            return {n: beats[n].counters.get("rejected_messages", 0) - before[n] for n in ports}

        try:
            wait(lambda: all(counted()[n] >= must_refuse[n] for n in ports), 60,
                 "the daemons' counts of refused messages")
        except AssertionError as exc:
            log(str(exc))
        time.sleep(1.2)
        dead = crashed(children)
        answer = None
        if children["planner"].proc.poll() is None:
            from runtime.client import send_goal

            answer = send_goal(session, keys, GoalMessage(x=50.0, y=0.0), 30.0)
        goal_replies = sum(1 for r in replies if r.ok is not None)
        callback_errors = sum(beats[n].counters.get("callback_errors", 0) for n in beats)
        return {
            "fuzzed_messages": count,
            "fuzz_sent_per_daemon": dict(sent),
            "fuzz_kinds": dict(kinds),
            "fuzz_refusals_expected": dict(must_refuse),
            "fuzz_refusals_counted": counted(),
            "fuzz_goal_queries": queries_sent,
            "fuzz_goal_replies": goal_replies,
            "fuzz_rate_msg_per_s": round(count / sending_s),
            "fuzz_callback_errors": callback_errors,
            "fuzz_crashed": dead,
            "fuzz_planner_answers_after": isinstance(answer, GoalReply),
        }
    finally:
        if session is not None:
            session.close()
        for child in children.values():
            child.stop()
            child.close()


# -- 2. infeasible plans -----------------------------------------------------------------


def infeasible_phase(stack: WalkingStack, repeats: int) -> dict[str, Any]:
    """Every kind of infeasible plan, ``repeats`` times each, to the standing robot's gait."""
    keys, bus = stack.keys, stack.bus
    acks: dict[str, PlanAck] = {}
    bases: list[np.ndarray] = []
    targets_sent: list[np.ndarray] = []  # the gait's joint targets meanwhile
    bus.subscribe(keys.plan_ack, PlanAck, lambda _e, a: acks.__setitem__(a.plan_id, a))
    bus.subscribe(keys.joint_command, JointCommand,
                  lambda _e, c: targets_sent.append(np.asarray(c.positions, dtype=float)))
    bus.subscribe(keys.robot_state, RobotState,
                  lambda _e, s: bases.append(np.asarray(s.base_position, dtype=float)))
    assert stack.gait is not None
    left, right = np.asarray(stack.gait.left_foot), np.asarray(stack.gait.right_foot)
    good = plan_from(left, right, target=(0.6, 0.0))
    time.sleep(0.5)
    start_base = bases[-1].copy()
    status_start = len(stack.status)
    sent = 0
    by_kind: dict[str, list[str]] = {}
    for r in range(repeats):
        for name, payload in infeasible_plans(good, tag=f"-{r}").items():
            plan_id = msgpack.unpackb(payload, raw=False)["body"]["plan_id"]
            stack.session.put(keys.plan, payload)
            sent += 1
            try:
                wait(lambda i=plan_id: i in acks, 10, f"the ack of {plan_id}")
            except AssertionError:
                by_kind.setdefault(name, []).append("(no ack)")
                continue
            by_kind.setdefault(name, []).append(acks[plan_id].reason
                                                if not acks[plan_id].accepted else "ACCEPTED")
    time.sleep(0.5)
    moved = float(np.max(np.linalg.norm(np.asarray(bases[-200:]) - start_base, axis=1)))
    joint_change = float(np.max(np.abs(np.asarray(targets_sent) - targets_sent[0])))
    executing = [s for s in stack.status[status_start:] if s.state == ExecutionState.EXECUTING]
    accepted = sum(1 for reasons in by_kind.values() for r in reasons if r == "ACCEPTED")
    unanswered = sum(1 for reasons in by_kind.values() for r in reasons if r == "(no ack)")
    return {
        "infeasible_plans_sent": sent,
        "infeasible_plans_accepted": accepted,
        "infeasible_plans_unanswered": unanswered,
        "infeasible_reasons": {k: v[0] for k, v in by_kind.items()},
        "infeasible_base_moved_mm": round(1e3 * moved, 2),  # the robot's own estimate
        "infeasible_joint_targets_changed_rad": joint_change,
        "infeasible_executing_statuses": len(executing),
    }


# -- 3. planner killed mid-walk ----------------------------------------------------------


def kill_trials(stack: WalkingStack, trials: int, rng: np.random.Generator,
                first: int = 0) -> list[KillTrial]:
    """Up to ``trials`` planner kills at random moments of walks between x = 0.3 and 0.9.

    They end early when the robot fell (the simulator stops stepping) or a daemon of
    the stack is gone.
    """
    results = []
    for i in range(first, first + trials):
        try:
            trial = planner_kill_trial(stack, goal=(0.9, 0.0), next_goal=(0.3, 0.0), rng=rng)
        except AssertionError as exc:  # a wait timed out (the walk never started, ...)
            trial = KillTrial(goal=(0.9, 0.0), problems=[str(exc)],
                              fallen=stack.robot_fallen)
        results.append(trial)
        log(f"kill {i + 1}: killed {trial.kill_after_s:.2f} s into the walk during "
            f"step {trial.step_at_kill} of {trial.steps_planned}; {trial.final_state} "
            f"({trial.detail}); planner back in {trial.restart_s:.1f} s; "
            f"{'ok' if trial.ok else trial.problems}")
        if trial.fallen or stack.robot_fallen:
            break
        if any(c.proc.poll() is not None for n, c in stack.children.items()):
            log("a daemon of the walking stack is gone: the trials end here")
            break
    return results


def kill_figures(results: list[KillTrial]) -> dict[str, Any]:
    """The planner-kill figures of all trials."""
    return {
        "planner_kill_trials": len(results),
        "planner_kill_falls": sum(1 for t in results if t.fallen),  # stop or after restart
        "planner_kill_falls_in_the_stop": sum(1 for t in results
                                              if t.fallen and not t.fell_after_restart),
        "planner_kill_ok": sum(1 for t in results if t.ok),
        "planner_kill_stopped_mid_walk": sum(1 for t in results if t.final_state == "stopped"),
        "planner_kill_restart_median_s": round(float(np.median([t.restart_s for t in results
                                                                if t.restart_s])), 2)
        if any(t.restart_s for t in results) else None,
        "planner_kill_problems": [p for t in results for p in t.problems],
    }


# -- 3b. link cut between two hosts -------------------------------------------------------


def link_cut_phase(out: Path, trials: int, rng: np.random.Generator) -> dict[str, Any]:
    """``trials`` cable pulls mid-walk between two network namespaces (a fresh stack each)."""
    from tests.reliability.link_cut import (
        TwoHosts,
        TwoHostStack,
        link_cut_trial,
        namespaces_available,
    )

    why = namespaces_available()
    if why:
        log(f"link cut: not measured ({why})")
        return {}
    results, falls = [], 0
    for i in range(trials):
        with TwoHosts() as hosts:
            stack = TwoHostStack(hosts, out / f"cut-{i}")
            try:
                stack.start()
                trial = link_cut_trial(stack, goal=(0.9, 0.0), next_goal=(0.3, 0.0), rng=rng)
            finally:
                findings = stack.close()
        fell = trial.fallen or bool(findings.get("fell", False))
        falls += fell
        results.append(trial)
        log(f"link cut {i + 1}/{trials}: cut {trial.cut_after_s:.2f} s into the walk during "
            f"step {trial.step_at_cut} of {trial.steps_planned}; {trial.final_state or '-'} "
            f"{trial.stopped_after_cut_s:.1f} s after the cut ({trial.detail}); "
            f"{'ok' if trial.ok else trial.problems}")
    return {
        "link_cut_trials": len(results),
        "link_cut_falls": falls,
        "link_cut_ok": sum(1 for t in results if t.ok),
        "link_cut_problems": [p for t in results for p in t.problems],
    }


# -- 4. load -----------------------------------------------------------------------------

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
        wait(lambda: awaited <= set(beats) and gait_states, 20, "heartbeats")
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


def restart_phase(out: Path) -> dict[str, Any]:
    """The simulator restarted under a running planner and gait (tests/reliability/sim_restart)."""
    from tests.reliability.sim_restart import sim_restart_trial

    stack = WalkingStack(out)
    try:
        stack.start()
        trial = sim_restart_trial(stack, goal=(0.3, 0.0))
    finally:
        findings = stack.close()
    log(f"sim restart: {trial}")
    return {"sim_restart_crashes": len(trial.crashed),
            "sim_restart_status_names_sim": trial.status_names_sim,
            "sim_restart_goal_while_down": trial.goal_reason_while_down,
            "sim_restart_gait_state_after_s": trial.gait_state_after_s,
            "sim_restart_new_goal": trial.new_goal_state,
            "sim_restart_falls": int(bool(findings.get("fell", False))),
            "sim_restart_ok": trial.ok,
            "sim_restart_problems": trial.problems}


def stalls_phase(quick: bool) -> dict[str, Any]:
    """Stops spread over two walks, under the shipped driver and (full run) holding."""
    from robot_sim.command_loss import CommandLossParams
    from tests.reliability.gait_stall_trials import FLAT_WALK as FLAT
    from tests.reliability.gait_stall_trials import STAIRCASE, stall_trial

    # [s] first stop, last, every: the flat walk's second to fifth swings, the whole climb
    walks = {"flat": (FLAT, 1.0, 3.4, 0.6 if quick else 0.1),
             "stairs": (STAIRCASE, 1.0, 8.5, 1.5 if quick else 0.2)}
    drivers = {"driver": CommandLossParams()}
    if not quick:  # the motion board's default: the last targets held for ever
        drivers["hold"] = CommandLossParams(timeout_s=0.0)
    out: dict[str, Any] = {}
    for name, driver in drivers.items():
        trials = []
        for walk, (scenario, first, last, every) in walks.items():
            for stop in np.arange(first, last, every):
                trial = stall_trial(scenario, float(stop), driver)
                trials.append(trial)
                after = trial.double_support_after_s
                log(f"stall {name} {walk} {trial.stop_s:.2f} s: lifted {trial.lifted or '-'}, "
                    f"fell {trial.fell}, both feet after "
                    f"{'never' if after is None else f'{after:.2f} s'}, "
                    f"tilt max {trial.max_tilt_deg:.1f} deg")
        key = "stall" if name == "driver" else "stall_hold"
        lifted = [t for t in trials if t.lifted]
        out[f"{key}_trials"] = len(trials)
        out[f"{key}_mid_swing"] = len(lifted)
        out[f"{key}_falls"] = sum(t.fell for t in trials)
        out[f"{key}_not_on_both_feet"] = sum(t.double_support_after_s is None for t in trials)
        standing = [t.double_support_after_s for t in trials
                    if t.double_support_after_s is not None]
        out[f"{key}_on_both_feet_max_s"] = round(max(standing), 2) if standing else None
        out[f"{key}_tilt_max_deg"] = round(max(t.max_tilt_deg for t in trials), 1)
    return out


PHASES = ("fuzz", "infeasible", "kills", "cuts", "load", "access", "stalls", "restart")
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


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true",
                        help="5 planner kills, 2 walks under load (the fuzz is 10^5 either way)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--fuzz", type=int, default=100_000, help="fuzzed messages")
    parser.add_argument("--out", default="", help="logs here (default: a temporary folder)")
    parser.add_argument("--gait-rt-priority", type=int, default=0, metavar="N",
                        help="load phase: the gait daemon under SCHED_FIFO at priority N "
                             "(1-99; default 0: normal scheduling)")
    parser.add_argument("--load-configs", default="inherited,units",
                        help="load phase, in turn: inherited (every daemon at the bench's "
                             "own scheduling, before_* figures), units (as the unit files "
                             "ask), alone (the simulator and gait only, alone_*)")
    parser.add_argument("--load-alternate", default="", metavar="CONFIGS",
                        help="load phase: instead, one stack walking on while the "
                             f"configurations ({','.join(AB_CONFIGS)}) take turns on the "
                             "running daemons (ab_* figures; needs root)")
    parser.add_argument("--load-segment-s", type=float, default=10.0,
                        help="--load-alternate: seconds per turn")
    parser.add_argument("--load-repeats", type=int, default=1, metavar="N",
                        help="load phase: the configurations N times, the order reversed "
                             "each time")
    parser.add_argument("--phases", default=",".join(PHASES),
                        help=f"comma-separated, of {','.join(PHASES)} (default: all)")
    args = parser.parse_args()
    phases = set(args.phases.split(","))
    if not phases <= set(PHASES):
        parser.error(f"unknown phase in --phases: {sorted(phases - set(PHASES))}")
    if not 0 <= args.gait_rt_priority <= 99:
        parser.error("--gait-rt-priority: from 0 (off) to 99")
    out = Path(args.out or tempfile.mkdtemp(prefix="stairs-bench-faults-"))
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(args.seed)
    trials = 5 if args.quick else 20
    figures: dict[str, Any] = {}
    started = time.monotonic()

    log(f"logs in {out}")
    if "fuzz" in phases:
        log(f"fuzz: {args.fuzz} messages")
        figures.update(fuzz_phase(out / "fuzz", args.fuzz, args.seed))
    walk_crashed: list[str] = []
    results: list[KillTrial] = []
    referee_falls = 0
    for attempt in range(3 if phases & {"infeasible", "kills"} else 0):
        # a fall stops the simulator: a new robot for the rest of the trials
        stack = WalkingStack(out / f"walk-{attempt}")
        try:
            stack.start()
            if attempt == 0 and "infeasible" in phases:
                log("infeasible plans to the standing robot")
                figures.update(infeasible_phase(stack, repeats=2 if args.quick else 10))
            if "kills" in phases:
                log(f"planner kills: {trials - len(results)} trials (stack {attempt + 1})")
                results += kill_trials(stack, trials - len(results), rng, first=len(results))
            # the planner a trial killed and did not restart (the robot fell) is no crash
            walk_crashed += crashed({n: c for n, c in stack.children.items()
                                     if c.proc.poll() != -signal.SIGKILL})
        finally:
            findings = stack.close()
        referee_falls += bool(findings.get("fell", False))
        if len(results) >= trials or walk_crashed or "kills" not in phases:
            break
    if "kills" in phases:
        figures.update(kill_figures(results))
        figures["referee_falls"] = referee_falls
    if "cuts" in phases:
        log("link cuts between two network namespaces")
        figures.update(link_cut_phase(out / "cuts", 3 if args.quick else 5, rng))
    if "load" in phases:
        configs = args.load_configs.split(",")
        if not set(configs) <= set(LOAD_CONFIGS):
            parser.error(f"--load-configs: of {','.join(LOAD_CONFIGS)}")
        if args.load_alternate:
            turns = args.load_alternate.split(",")
            if not set(turns) <= set(AB_CONFIGS):
                parser.error(f"--load-alternate: of {','.join(AB_CONFIGS)}")
            figures.update(load_phase(out / "load-ab", walks=0,
                                      rt_priority=args.gait_rt_priority, alternate=turns,
                                      segment_s=args.load_segment_s,
                                      rounds=max(2, args.load_repeats)))
        else:
            figures.update(load_runs(out, configs, args.load_repeats,
                                     2 if args.quick else 4, args.gait_rt_priority))
    if "restart" in phases:
        log("restart: the simulator stopped for 3 s under a standing stack, then restarted")
        figures.update(restart_phase(out / "restart"))
    if "stalls" in phases:
        log("stalls: the walking controller goes quiet mid-walk (offline)")
        figures.update(stalls_phase(args.quick))
    if "access" in phases:
        log("access control: intruders against the secured stack")
        from bench._access_trials import run_access_trials

        access = run_access_trials(n=20 if args.quick else 100, work_dir=str(out / "access"),
                                   progress=log)
        figures.update({k: v for k, v in access.items() if k.startswith("unauthorized_")})
        if not access.get("daemons_alive", True):
            figures["access_daemons_dead"] = 1
    dead = figures.get("fuzz_crashed", []) + walk_crashed + figures.get("load_crashed", [])
    figures["daemon_crashes"] = (len(dead) + figures.pop("access_daemons_dead", 0)
                                 + figures.get("sim_restart_crashes", 0))
    figures["wall_time_s"] = round(time.monotonic() - started, 1)

    rows = [("fuzzed messages (all keys + goal queryable)", figures.get("fuzzed_messages")),
            ("  refusals expected / counted",
             f"{figures.get('fuzz_refusals_expected')} / {figures.get('fuzz_refusals_counted')}"),
            ("  goal queries answered", f"{figures.get('fuzz_goal_replies')} of "
                                        f"{figures.get('fuzz_goal_queries')}"),
            ("daemon crashes", figures.get("daemon_crashes")),
            ("infeasible plans sent / accepted", f"{figures.get('infeasible_plans_sent')} / "
                                                 f"{figures.get('infeasible_plans_accepted')}"),
            ("  robot base moved [mm]", figures.get("infeasible_base_moved_mm")),
            ("planner kills / falls / ok", f"{figures.get('planner_kill_trials')} / "
                                           f"{figures.get('planner_kill_falls')} / "
                                           f"{figures.get('planner_kill_ok')}"),
            ("link cuts / falls / ok", f"{figures.get('link_cut_trials')} / "
                                       f"{figures.get('link_cut_falls')} / "
                                       f"{figures.get('link_cut_ok')}"),
            ("gait deadline misses under load (robot periods)",
             f"{figures.get('gait_deadline_misses_under_load')} of "
             f"{figures.get('robot_periods_under_load')} (before: "
             f"{figures.get('before_gait_deadline_misses_under_load')} of "
             f"{figures.get('before_robot_periods_under_load')})"),
            ("gait ticks over 10 ms under load",
             f"{figures.get('gait_ticks_over_period_under_load')} of "
             f"{figures.get('gait_ticks_under_load')} (before: "
             f"{figures.get('before_gait_ticks_over_period_under_load')} of "
             f"{figures.get('before_gait_ticks_under_load')})"),
            ("gait tick p99 / max under load [ms]",
             f"{figures.get('gait_tick_p99_under_load_ms')} / "
             f"{figures.get('gait_tick_max_under_load_ms')} (before: "
             f"{figures.get('before_gait_tick_p99_under_load_ms')} / "
             f"{figures.get('before_gait_tick_max_under_load_ms')})"),
            ("load average (1 min) before / after",
             f"{figures.get('load_average_1min')} (before: "
             f"{figures.get('before_load_average_1min')})"),
            ("depth under load [fps]", figures.get("load_depth_fps")),
            ("unauthorized goals sent / accepted",
             f"{figures.get('unauthorized_goals_sent')} / "
             f"{figures.get('unauthorized_goals_accepted')}"),
            ("unauthorized commands accepted", figures.get("unauthorized_commands_accepted")),
            ("stalls: trials / mid-swing / falls / not on both feet",
             f"{figures.get('stall_trials')} / {figures.get('stall_mid_swing')} / "
             f"{figures.get('stall_falls')} / {figures.get('stall_not_on_both_feet')}"),
            ("stalls, the driver holding: falls / not on both feet",
             f"{figures.get('stall_hold_falls')} / {figures.get('stall_hold_not_on_both_feet')}"),
            ("unauthorized state messages sent / accepted",
             f"{figures.get('unauthorized_states_sent')} / "
             f"{figures.get('unauthorized_states_accepted')}")]
    width = max(len(r[0]) for r in rows)
    for name, value in rows:
        print(f"{name:<{width}}  {value}")
    keys = ("planner_kill_trials", "planner_kill_falls", "link_cut_trials", "link_cut_falls",
            "unauthorized_goals_sent",
            "unauthorized_goals_accepted", "unauthorized_commands_accepted", "fuzzed_messages",
            "daemon_crashes", "infeasible_plans_sent", "infeasible_plans_accepted",
            "gait_deadline_misses_under_load", "gait_tick_p99_under_load_ms")
    last = {k: figures[k] for k in keys if k in figures}
    last.update({k: v for k, v in figures.items() if k not in last and (not isinstance(
        v, (list, dict)) or k.endswith("load_average_1min") or k == "load_runs")})
    print(json.dumps(last))
    return 0


if __name__ == "__main__":
    sys.exit(main())
