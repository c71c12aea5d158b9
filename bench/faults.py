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
4. load (``bench/support/load_phase.py``): the robot walking back and forth (plans
   sent to its gait daemon), depth at 30 fps (VGA, live clock) fused by the
   planner, the Rerun bridge recording everything, a second planner daemon
   planning back to back: the gait daemon's missed deadlines (ticks over its
   10 ms period) and tick times;
5. access control (``bench/support/access_trials.py``, the secured configs): four
   intruders (no credentials, a wrong password, a valid identity without
   permission, a certificate of another CA) send goals, plans, cancels, joint
   commands and messages on the state keys; what got through.

6. stalls (offline, pybullet; ``bench/support/stall_phase.py``): the walking
   controller goes quiet at moments spread over a flat walk and the 4 cm
   staircase; each later period runs on what the robot's driver makes of the
   silence (``robot_sim.command_loss``, the simulator daemon's): falls, and
   whether the robot stands on both feet within its stop time; against the
   driver holding the last targets;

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
import signal
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the fault harness lives beside the tests that use it

import msgpack  # noqa: E402
import numpy as np  # noqa: E402
import zenoh  # noqa: E402

from bench.support.fault_log import crashed, log  # noqa: E402
from bench.support.fault_table import last_line, print_table  # noqa: E402
from bench.support.load_phase import AB_CONFIGS, LOAD_CONFIGS, load_phase, load_runs  # noqa: E402
from bench.support.stall_phase import stalls_phase  # noqa: E402
from protocol import (  # noqa: E402
    ExecutionState,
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
from tests.reliability.bad_plans import infeasible_plans, plan_from  # noqa: E402
from tests.reliability.fuzz import Fuzzer, expected_refusal, targets  # noqa: E402
from tests.reliability.harness import (  # noqa: E402
    DaemonProcess,
    free_port,
    gait_args,
    planner_args,
    sim_args,
    wait_until,
)
from tests.reliability.walking_stack import (  # noqa: E402
    FLAT_WALK,
    KillTrial,
    WalkingStack,
    planner_kill_trial,
)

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
        wait_until(lambda: set(beats) >= set(ports), 10, "every daemon's heartbeat")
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
            wait_until(lambda: all(counted()[n] >= must_refuse[n] for n in ports), 60,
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
                wait_until(lambda i=plan_id: i in acks, 10, f"the ack of {plan_id}")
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


PHASES = ("fuzz", "infeasible", "kills", "cuts", "load", "access", "stalls", "restart")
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
        from support.access_trials import run_access_trials

        access = run_access_trials(n=20 if args.quick else 100, work_dir=str(out / "access"),
                                   progress=log)
        figures.update({k: v for k, v in access.items() if k.startswith("unauthorized_")})
        if not access.get("daemons_alive", True):
            figures["access_daemons_dead"] = 1
    dead = figures.get("fuzz_crashed", []) + walk_crashed + figures.get("load_crashed", [])
    figures["daemon_crashes"] = (len(dead) + figures.pop("access_daemons_dead", 0)
                                 + figures.get("sim_restart_crashes", 0))
    figures["wall_time_s"] = round(time.monotonic() - started, 1)

    print_table(figures)
    print(json.dumps(last_line(figures)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
