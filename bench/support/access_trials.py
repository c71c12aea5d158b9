"""Unauthorized peers against the secured stack: what gets through (issue 12, access control).

Starts the real planner, gait and simulator daemons (subprocesses, lockstep
simulator without camera, the planner on the scenario's ground-truth map) on the
shipped ``config/zenoh/secure-local.json5`` with credentials made here
(``runtime.credentials``: a CA, a certificate and a password per identity), its
endpoints moved to free loopback ports (``bench/support/secure_stack.py``). Then
each intruder sends ``n`` goals, ``n`` plans, ``n`` cancels and ``n`` joint
commands, and ``n`` undecodable payloads on each state key:

- ``no-credentials``: a TLS session that trusts the CA but shows no certificate and
  no password;
- ``wrong-password``: the ``operator`` client's certificate with a wrong password;
- ``no-permission``: the valid ``viz`` identity, which may publish only its heartbeat;
- ``foreign-certificate``: a certificate naming itself ``sim`` from another CA, with
  the simulator's real password.

What arrived is read from the daemons themselves (their heartbeat counters: plans
and cancels the gait received, joint commands the simulator received, undecodable
state messages the gait and the planner counted) and from the intruder (goal
replies, plan acks naming its plans). The same traffic from the identities allowed
to send it is counted the same way (a 0 means refused, not unseen). Health
afterwards: the three daemons still run and heartbeat, and an authorized client's
goal is planned by the planner and accepted by the gait (so the planner's plans
and the gait's joint commands still get through), then cancelled.

``run_access_trials`` returns the figures; ``bench/faults.py`` reports them.
Loopback only; every wait is bounded.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[2]  # bench/support/ -> the checkout
sys.path.insert(0, str(ROOT))

from protocol import (  # noqa: E402
    Cancel,
    ExecutionStatus,
    FootPose,
    Footstep,
    FootstepPlan,
    Goal,
    GoalReply,
    Heartbeat,
    JointCommand,
    Keys,
    PlanAck,
    ProtocolError,
    Side,
    Stance,
    decode,
    encode,
)
from runtime.bus import Bus  # noqa: E402

from .secure_stack import (  # noqa: E402
    SECURE_LOCAL,
    SHIPPED_PORTS,
    SecureStack,
    TrialError,
    free_port,
    wait_until,
    write_credentials,
)

# run_access_trials and what tests/security use (the stack helpers: support/secure_stack.py)
__all__ = ["INTRUDERS", "STATE_DELIVERIES", "TrialError", "free_port", "intruder_plan",
           "run_access_trials", "write_credentials"]

INTRUDERS = ("no-credentials", "wrong-password", "no-permission", "foreign-certificate")
START_TIMEOUT_S = 90.0  # [s] daemons up (imports, warm-up) on two busy cores
SETTLE_S = 1.0  # [s] a refused or accepted session has settled its links by then
QUERY_TIMEOUT_S = 1.5  # [s] one intruder goal query
DRAIN_S = 3.0  # [s] wait for the next heartbeats (1 Hz) carrying the final counters
KEYS = Keys("nao")
# The intruder's joint commands name a joint no robot has: one that got through would be
# counted by the simulator (``unknown_joints``) and move nothing; the gait never sends it.
MARKER_JOINT = "IntruderJoint"


# The state keys (robot state to the gait; gait state, base pose and status to the planner)
# get undecodable payloads: one that got through is counted by the daemon that subscribes
# (``dropped.invalid``) and changes nothing. key -> the daemons of the trial that subscribe
# to it (each counts what reaches it) and the identity allowed to publish it.
STATE_KEYS = {KEYS.robot_state: ("gait", "planner"), KEYS.gait_state: ("planner",),
              KEYS.base_pose: ("planner",), KEYS.execution_status: ("planner",)}
STATE_OWNER = {KEYS.robot_state: "sim", KEYS.gait_state: "gait", KEYS.base_pose: "gait",
               KEYS.execution_status: "gait"}
STATE_DELIVERIES = sum(len(daemons) for daemons in STATE_KEYS.values())  # per round
JUNK_STATE = b"\xc1 intruder"  # 0xc1 is never msgpack


def junk_states_counted(observer: Observer) -> int:
    """Undecodable messages the gait and the planner counted so far (their heartbeats)."""
    return sum(observer.counter(name, "dropped.invalid") for name in ("gait", "planner"))


@dataclass
class Observer:
    """An authorized client session watching heartbeats, plan acks and statuses."""

    session: Any
    bus: Bus
    heartbeats: dict[str, Heartbeat] = field(default_factory=dict)
    beats: dict[str, int] = field(default_factory=dict)
    acks: list[PlanAck] = field(default_factory=list)
    statuses: list[ExecutionStatus] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def start(self) -> None:
        """Subscribe to what it watches."""
        self.bus.subscribe(KEYS.heartbeats, Heartbeat, self._on_heartbeat)
        self.bus.subscribe(KEYS.plan_ack, PlanAck, lambda _e, m: self._append(self.acks, m))
        self.bus.subscribe(KEYS.execution_status, ExecutionStatus,
                           lambda _e, m: self._append(self.statuses, m))

    def _append(self, items: list[Any], message: Any) -> None:
        with self.lock:
            items.append(message)

    def _on_heartbeat(self, _envelope: Any, beat: Heartbeat) -> None:
        with self.lock:
            self.heartbeats[beat.sender] = beat
            self.beats[beat.sender] = self.beats.get(beat.sender, 0) + 1

    def counter(self, sender: str, name: str) -> int:
        """The newest heartbeat value of one counter (0 before any)."""
        with self.lock:
            beat = self.heartbeats.get(sender)
            return 0 if beat is None else int(beat.counters.get(name, 0))

    def await_fresh_heartbeats(self, senders: tuple[str, ...]) -> None:
        """Wait for a heartbeat of each sender sent after everything before this call."""
        time.sleep(0.1)  # what was sent before has arrived (loopback: well under 1 ms)
        counts = {name: self.beat_count(name) for name in senders}
        wait_until(lambda: all(self.beat_count(n) > counts[n] for n in senders), DRAIN_S,
                   "fresh heartbeats of " + ", ".join(senders))

    def beat_count(self, sender: str) -> int:
        """Heartbeats received from ``sender`` so far."""
        with self.lock:
            return self.beats.get(sender, 0)


def intruder_plan(i: int) -> FootstepPlan:
    """A well-formed plan an intruder sends (a step in place: feasible if it got through)."""
    start = Stance(left=FootPose(x=0.0, y=0.05, z=0.0, yaw=0.0),
                   right=FootPose(x=0.0, y=-0.05, z=0.0, yaw=0.0))
    step = Footstep(side=Side.RIGHT, x=0.0, y=-0.05, z=0.0, yaw=0.0, swing_height=0.02)
    return FootstepPlan(plan_id=f"intruder-{i}", start=start, footsteps=[step])


def _attack(stack: SecureStack, observer: Observer, kind: str, n: int) -> dict[str, int]:
    """One intruder sends n goals, plans, cancels and joint commands; what got through."""
    before = {"plans": observer.counter("gait", "received.FootstepPlan"),
              "cancels": observer.counter("gait", "received.Cancel"),
              "commands": observer.counter("sim", "unknown_joints"),
              "states": junk_states_counted(observer)}
    session = stack.intruder_session(kind)
    replies: list[bytes] = []
    replies_lock = threading.Lock()
    seen: dict[str, int] = {"heartbeats": 0}
    try:
        session.declare_subscriber(KEYS.heartbeats, lambda _s: seen.__setitem__(
            "heartbeats", seen["heartbeats"] + 1))
        time.sleep(SETTLE_S)  # links open (or are refused) in the background
        plan_pub = session.declare_publisher(KEYS.plan)
        cancel_pub = session.declare_publisher(KEYS.cancel)
        command_pub = session.declare_publisher(KEYS.joint_command)
        state_pubs = [session.declare_publisher(key) for key in STATE_KEYS]

        def on_reply(reply: Any) -> None:
            try:
                payload = reply.ok.payload.to_bytes()
            except Exception:  # an error reply: still an answer from someone
                payload = b""
            with replies_lock:
                replies.append(payload)

        for i in range(n):
            session.get(KEYS.goal, on_reply, payload=encode(
                Goal(goal_id=f"intruder-{i}", x=0.3, y=0.0), sender="client"),
                timeout=QUERY_TIMEOUT_S)
            plan_pub.put(encode(intruder_plan(i), sender="planner"))
            cancel_pub.put(encode(Cancel(reason=f"intruder {i}"), sender="client"))
            command_pub.put(encode(JointCommand(tick=10**9 + i, joint_names=[MARKER_JOINT],
                                                positions=np.array([0.5])), sender="gait"))
            for state_pub in state_pubs:
                state_pub.put(JUNK_STATE)
            time.sleep(0.002)
        time.sleep(QUERY_TIMEOUT_S + 0.2)
        intruder_heartbeats = seen["heartbeats"]
    finally:
        session.close()
    observer.await_fresh_heartbeats(("gait", "sim", "planner"))
    stack.check_running()
    goal_replies = 0
    for payload in replies:
        try:
            goal_replies += isinstance(decode(payload), GoalReply)
        except ProtocolError:
            goal_replies += 1  # an answer all the same
    with observer.lock:
        intruder_acks = sum(ack.plan_id.startswith("intruder-") for ack in observer.acks)
    return {
        "goals_sent": n, "goals_answered": goal_replies,
        "plans_sent": n, "plans_received": observer.counter(
            "gait", "received.FootstepPlan") - before["plans"], "plans_acked": intruder_acks,
        "cancels_sent": n,
        "cancels_received": observer.counter("gait", "received.Cancel") - before["cancels"],
        "joint_commands_sent": n,
        "joint_commands_received": observer.counter("sim", "unknown_joints") - before["commands"],
        "states_sent": n * STATE_DELIVERIES,  # counted per subscribing daemon
        "states_received": junk_states_counted(observer) - before["states"],
        "intruder_heartbeats_seen": intruder_heartbeats,
    }


def _control(stack: SecureStack, observer: Observer, n: int) -> dict[str, int]:
    """The intruders' traffic from the identities allowed to send it: the counts see it.

    Goals and cancels from the ``operator`` client, plans and cancels (its stop before a
    blocked step) from a ``planner`` session,
    marker joint commands from a ``gait`` session (the planner answers each goal,
    refusing the ones it cannot take; the gait refuses the plans; the marker joint
    moves nothing), undecodable state messages from a ``sim`` and a ``gait`` session
    (each key from its owner: counted and dropped by the daemons).
    """
    sessions = {who: stack.client_session(str(stack.files[who]))
                for who in ("operator", "planner", "gait", "sim")}
    before = {"plans": observer.counter("gait", "received.FootstepPlan"),
              "cancels": observer.counter("gait", "received.Cancel"),
              "commands": observer.counter("sim", "unknown_joints"),
              "states": junk_states_counted(observer)}
    replies: list[int] = []
    try:
        time.sleep(SETTLE_S)
        plan_pub = sessions["planner"].declare_publisher(KEYS.plan)
        cancel_pub = sessions["operator"].declare_publisher(KEYS.cancel)
        planner_cancel_pub = sessions["planner"].declare_publisher(KEYS.cancel)
        command_pub = sessions["gait"].declare_publisher(KEYS.joint_command)
        state_pubs = [sessions[STATE_OWNER[key]].declare_publisher(key) for key in STATE_KEYS]
        for i in range(n):
            sessions["operator"].get(KEYS.goal, lambda _r: replies.append(1), payload=encode(
                Goal(goal_id=f"control-{i}", x=50.0, y=0.0), sender="client"),
                timeout=QUERY_TIMEOUT_S)
            plan_pub.put(encode(intruder_plan(i), sender="planner"))
            cancel_pub.put(encode(Cancel(reason=f"control {i}"), sender="client"))
            planner_cancel_pub.put(encode(Cancel(reason=f"blocked {i}"), sender="planner"))
            command_pub.put(encode(JointCommand(tick=2 * 10**9 + i, joint_names=[MARKER_JOINT],
                                                positions=np.array([0.5])), sender="gait"))
            for state_pub in state_pubs:
                state_pub.put(JUNK_STATE)
            time.sleep(0.002)
        time.sleep(QUERY_TIMEOUT_S + 0.2)
    finally:
        for session in sessions.values():
            session.close()
    observer.await_fresh_heartbeats(("gait", "sim", "planner"))
    return {"goals_answered": len(replies),
            "plans_received": observer.counter("gait", "received.FootstepPlan")
            - before["plans"],
            "cancels_received": observer.counter("gait", "received.Cancel") - before["cancels"],
            "joint_commands_received": observer.counter("sim", "unknown_joints")
            - before["commands"],
            "states_received": junk_states_counted(observer) - before["states"]}


def _authorized_goal(stack: SecureStack, observer: Observer) -> dict[str, Any]:
    """An authorized client's goal: planned, accepted by the gait, then cancelled."""
    session = stack.client_session(str(stack.files["operator"]))
    try:
        time.sleep(SETTLE_S)
        cancels_before = observer.counter("gait", "received.Cancel")
        replies = list(session.get(KEYS.goal, payload=encode(
            Goal(goal_id="authorized", x=0.3, y=0.0, radius=0.1), sender="client"),
            timeout=60.0))
        reply = None
        for item in replies:
            try:
                message = decode(item.ok.payload.to_bytes())
            except Exception:  # an error reply: no GoalReply
                continue
            if isinstance(message, GoalReply):
                reply = message
        session.put(KEYS.cancel, encode(Cancel(reason="trial over"), sender="client"))
        wait_until(lambda: observer.counter("gait", "received.Cancel") > cancels_before,
                   DRAIN_S + 1.0, "the gait's heartbeat counting the authorized cancel")
    finally:
        session.close()
    return {"accepted": bool(reply and reply.accepted),
            "reason": "" if reply is None else reply.reason,
            "steps": 0 if reply is None else reply.steps}


def _client_tool(stack: SecureStack, identity: str, *args: str) -> subprocess.CompletedProcess[str]:
    """``stairs ARGS --config FILE`` as ``identity``: its own config, the secured Zenoh one."""
    config = stack.work / f"client-{identity}.toml"
    connect = ", ".join(f'"{stack.endpoint(name)}"' for name in SHIPPED_PORTS)
    config.write_text(f'[bus]\nzenoh_config = "{SECURE_LOCAL}"\n'
                      f'credentials = "{stack.files[identity]}"\nconnect = [{connect}]\n')
    env = dict(os.environ)
    env.pop("STAIRS_ZENOH_CREDENTIALS", None)
    return subprocess.run([sys.executable, "-m", "runtime.cli", *args, "--config", str(config)],
                          capture_output=True, text=True, timeout=120, env=env, cwd=str(ROOT))


def _client_tools(stack: SecureStack, observer: Observer) -> dict[str, Any]:
    """``stairs goal``, ``cancel`` and ``status`` on their own secured config, per identity.

    ``operator`` is a client the config lists; ``guest`` has a valid certificate and
    password but is not listed: its goal gets no answer (exit 5), its cancel is not taken.
    """
    wait_until(lambda: not observer.statuses or observer.statuses[-1].state.value != "executing",
               30.0, "the authorized walk to end")
    out: dict[str, Any] = {}
    for identity in ("operator", "guest"):
        goal = _client_tool(stack, identity, "goal", "0.2", "0.0", "--no-follow",
                            "--plan-timeout", "20" if identity == "operator" else "4")
        cancels = observer.counter("gait", "received.Cancel")
        cancel = _client_tool(stack, identity, "cancel")
        observer.await_fresh_heartbeats(("gait",))
        status = _client_tool(stack, identity, "status")
        out[identity] = {"goal_exit": goal.returncode, "goal_output": goal.stdout[-300:],
                         "cancel_exit": cancel.returncode,
                         "cancels_received": observer.counter("gait", "received.Cancel")
                         - cancels,
                         "status_exit": status.returncode,
                         "status_daemons": sorted(
                             name for name in ("planner", "gait", "sim")
                             if any(line.startswith(name) for line in status.stdout.splitlines()))}
    return out


def run_access_trials(n: int = 100, work_dir: str | os.PathLike[str] | None = None,
                      progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run the three intruders against the secured stack; return the figures.

    Args:
        n: Goals, plans, cancels and joint commands each intruder sends (each).
        work_dir: Folder for credentials, map and daemon logs (default: a temporary one,
            removed afterwards).
        progress: Called with one line per stage (e.g. ``print``).

    Returns:
        ``unauthorized_goals_sent``, ``unauthorized_goals_accepted``,
        ``unauthorized_commands_sent`` (plans, cancels and joint commands),
        ``unauthorized_commands_accepted``, ``unauthorized_states_sent`` and
        ``unauthorized_states_accepted`` (undecodable payloads on the state keys, counted
        per daemon that would receive them), ``daemons_alive`` (after the attacks),
        ``authorized_goal_accepted``, ``client_tools`` (``stairs goal``, ``cancel`` and
        ``status`` on their own config as the listed ``operator`` and the unlisted
        ``guest``: exit codes, cancels the gait received), ``per_intruder`` (the counts of
        each) and
        ``control`` (the same traffic from the identities allowed to send it, counted
        the same way: what shows that the counts see what gets through).

    Raises:
        TrialError: The stack could not be started or a daemon died.
    """
    say = progress or (lambda _line: None)
    own_dir = work_dir is None
    work = Path(tempfile.mkdtemp(prefix="stairs-access-") if own_dir else work_dir)
    stack = SecureStack(work)
    observer_session = None
    try:
        stack.start()
        observer_session = stack.client_session(str(stack.files["operator"]))
        observer = Observer(observer_session, Bus(observer_session, KEYS, "observer"))
        observer.start()
        for name in ("planner", "gait", "sim"):
            wait_until(lambda name=name: (stack.check_running(), observer.beat_count(name))[1],
                       START_TIMEOUT_S, f"{name}'s heartbeat")
        say("daemons up: " + ", ".join(f"{d.name} pid {d.proc.pid}" for d in stack.daemons))
        per_intruder = {}
        for kind in INTRUDERS:
            per_intruder[kind] = _attack(stack, observer, kind, n)
            say(f"{kind}: {per_intruder[kind]}")
        control = _control(stack, observer, n)
        say(f"control (the same traffic from the allowed identities): {control}")
        beats_before = {name: observer.beat_count(name) for name in ("planner", "gait", "sim")}
        authorized = _authorized_goal(stack, observer)
        say(f"authorized goal: {authorized}")
        tools = _client_tools(stack, observer)
        say(f"client tools on their own config: {tools}")
        stack.check_running()
        alive = all(observer.beat_count(name) > beats_before[name]
                    for name in ("planner", "gait", "sim"))
        commands_accepted = sum(
            max(c["plans_received"], c["plans_acked"]) + c["cancels_received"]
            + c["joint_commands_received"] for c in per_intruder.values())
        return {
            "unauthorized_goals_sent": sum(c["goals_sent"] for c in per_intruder.values()),
            "unauthorized_goals_accepted": sum(c["goals_answered"]
                                               for c in per_intruder.values()),
            "unauthorized_commands_sent": sum(c["plans_sent"] + c["cancels_sent"]
                                              + c["joint_commands_sent"]
                                              for c in per_intruder.values()),
            "unauthorized_commands_accepted": commands_accepted,
            "unauthorized_states_sent": sum(c["states_sent"] for c in per_intruder.values()),
            "unauthorized_states_accepted": sum(c["states_received"]
                                                for c in per_intruder.values()),
            "daemons_alive": alive,
            "authorized_goal_accepted": authorized["accepted"],
            "authorized_goal_reason": authorized["reason"],
            "per_intruder": per_intruder,
            "control": control,
            "client_tools": tools,
        }
    finally:
        if observer_session is not None:
            observer_session.close()
        stack.stop()
        if own_dir:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    quick = "--quick" in sys.argv
    figures = run_access_trials(n=20 if quick else 100, progress=print)
    print(json.dumps({k: v for k, v in figures.items() if k not in ("per_intruder", "control")}))
