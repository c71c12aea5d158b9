"""Bad input: fuzzed messages on every subscribed key, infeasible plans sent to the robot.

The planner and gait daemons run in-process on loopback (their threads and
Zenoh callbacks are the real ones); a client session plays a hostile or
broken peer. A daemon never dies of a message, every refusal is counted in
its heartbeat's ``rejected_messages``, and an infeasible plan is refused with
its reason while the robot keeps standing. ``bench/faults.py`` sends 10^5
such messages; these tests send a few thousand.
"""

import threading
import time
from collections import Counter

import msgpack
import numpy as np
import pytest
import zenoh

from protocol import Goal as GoalMessage
from protocol import (
    GoalReply,
    JointCommand,
    Keys,
    PlanAck,
    RobotState,
    decode,
    encode,
)
from protocol.mapfile import save_map
from runtime.bus import Bus
from runtime.config import load_config
from runtime.daemons.gait import GaitDaemon, GaitDaemonConfig
from runtime.daemons.planner import PlannerDaemon, PlannerDaemonConfig
from runtime.service import BusConfig, open_session

from .bad_plans import FLAT, infeasible_plans, plan_from
from .fuzz import Fuzzer, expected_refusal, targets
from .harness import free_port, standing_robot_state, wait_until


class Daemons:
    """Planner and gait daemons in threads, and a client session connected to both."""

    def __init__(self, tmp_path, with_planner: bool = True) -> None:
        self.ports = {"planner": free_port(), "gait": free_port()}
        self.daemons = {}
        if with_planner:
            save_map(tmp_path / "map.npz", FLAT.rasterise())
            self.daemons["planner"] = PlannerDaemon(load_config(
                PlannerDaemonConfig, "config/planner.toml", [
                    "map_source=file", f"map_file={tmp_path / 'map.npz'}",
                    "planner.feasibility.flatness_tolerance=0.0", "ack_timeout_s=0.5",
                    f'bus.listen=["tcp/127.0.0.1:{self.ports["planner"]}"]',
                    'bus.zenoh_config=""']), base_dir="config")
        self.daemons["gait"] = GaitDaemon(load_config(GaitDaemonConfig, "config/gait.toml", [
            f'bus.listen=["tcp/127.0.0.1:{self.ports["gait"]}"]', 'bus.zenoh_config=""']))
        self.threads = {}
        for name, daemon in self.daemons.items():
            self.threads[name] = threading.Thread(target=daemon.run, daemon=True)
            self.threads[name].start()
        for name, daemon in self.daemons.items():
            wait_until(lambda d=daemon: d.state_word == "ready", 60, f"{name} ready")
        self.session = open_session(BusConfig(connect=tuple(
            f"tcp/127.0.0.1:{self.ports[name]}" for name in self.daemons)))
        self.keys = Keys("nao")
        self.bus = Bus(self.session, self.keys, "test")
        time.sleep(0.5)  # the client's subscriptions reach the daemons

    def alive(self) -> dict[str, bool]:
        return {name: self.threads[name].is_alive() and not d.stop_event.is_set()
                for name, d in self.daemons.items()}

    def rejected(self) -> dict[str, int]:
        return {name: d.rejected_messages() for name, d in self.daemons.items()}

    def close(self) -> None:
        self.session.close()
        for name, daemon in self.daemons.items():
            daemon.request_stop("test over")
            self.threads[name].join(10.0)


@pytest.fixture
def stack(tmp_path):
    daemons = Daemons(tmp_path)
    yield daemons
    daemons.close()


def send(stack: Daemons, target, payload: bytes, replies: list) -> None:
    if target.query:
        stack.session.get(target.key, lambda reply: replies.append(reply), payload=payload,
                          timeout=5.0)
    else:
        stack.session.put(target.key, payload, congestion_control=zenoh.CongestionControl.BLOCK)


def test_every_undecodable_message_is_counted_once(stack):
    ours = [t for t in targets(stack.keys) if t.daemon in stack.daemons]
    rng = np.random.default_rng(7)
    before = stack.rejected()
    sent: Counter[str] = Counter()
    replies: list = []
    for i in range(400):
        target = ours[i % len(ours)]
        payload = b"\xc1" + rng.bytes(int(rng.integers(0, 200)))  # 0xc1: never msgpack
        assert expected_refusal(target, payload)
        send(stack, target, payload, replies)
        for name in target.counted_by(stack.daemons):
            sent[name] += 1
    wait_until(lambda: all(stack.rejected()[n] - before[n] >= sent[n] for n in sent), 20,
               "every refusal counted")
    time.sleep(0.3)
    after = stack.rejected()
    assert {n: after[n] - before[n] for n in sent} == dict(sent), "each counted once"
    goal_queries = sum(1 for i in range(400) if ours[i % len(ours)].query)
    wait_until(lambda: len(replies) >= goal_queries, 10, "an answer to every bad goal")
    answers = [decode(r.ok.payload.to_bytes()) for r in replies if r.ok is not None]
    assert len(answers) == goal_queries
    assert all(isinstance(a, GoalReply) and not a.accepted and "bad goal" in a.reason
               for a in answers)
    assert all(stack.alive().values())


def test_fuzzed_messages_on_every_key_crash_nothing_and_are_counted(stack):
    ours = [t for t in targets(stack.keys) if t.daemon in stack.daemons]
    fuzzer = Fuzzer(seed=11)
    before = stack.rejected()
    must_refuse: Counter[str] = Counter()
    kinds: Counter[str] = Counter()
    replies: list = []
    count = 3000
    for target, kind, payload in fuzzer.stream(ours, count):
        kinds[kind] += 1
        for name in target.counted_by(stack.daemons):
            must_refuse[name] += expected_refusal(target, payload)
        send(stack, target, payload, replies)
    wait_until(lambda: all(stack.rejected()[n] - before[n] >= must_refuse[n]
                           for n in must_refuse), 60, "the refusals counted")
    assert all(stack.alive().values()), stack.alive()
    assert sum(d.b.counters["callback_errors"] for d in stack.daemons.values()) == 0
    # and they still work: a robot state gets its joint command, a goal its answer
    commands: list[JointCommand] = []
    stack.bus.subscribe(stack.keys.joint_command, JointCommand,
                        lambda _e, c: commands.append(c))
    time.sleep(0.3)
    states = stack.bus.publisher(stack.keys.robot_state, RobotState)
    # a fuzzed plan may have been walking when a state far ahead in time arrived: the gait
    # then takes it as a stalled loop and commands nothing until the joints have been
    # still for a while (runtime.daemons.gait), so the states go on until it answers
    deadline = time.monotonic() + 10.0
    tick = 10_000
    while not commands and time.monotonic() < deadline:
        states.put(standing_robot_state(tick))
        tick += 1
        time.sleep(0.01)
    wait_until(lambda: commands, 1, "joint commands after the fuzz")
    # the planner answers goals in turn: a fuzzed goal that was valid may still be planned
    # on the full counted budget (several seconds beside another test on 2 cores)
    answer = list(stack.session.get(stack.keys.goal, payload=encode(GoalMessage(x=50.0, y=0.0)),
                                    timeout=60.0))
    assert answer and answer[0].ok is not None, [
        r.err.payload.to_string() for r in answer if r.err is not None]
    assert isinstance(decode(answer[0].ok.payload.to_bytes()), GoalReply)
    print(f"{count} fuzzed messages {dict(kinds)}; refused by the protocol "
          f"{dict(must_refuse)}; counted {({n: stack.rejected()[n] - before[n] for n in before})}")


# -- infeasible plans sent straight to the gait daemon ----------------------------------------


def test_infeasible_plans_are_refused_with_the_reason_and_the_robot_stands(tmp_path):
    daemons = Daemons(tmp_path, with_planner=False)
    gait = daemons.daemons["gait"]
    stop = threading.Event()
    try:
        keys, bus = daemons.keys, daemons.bus
        acks: dict[str, PlanAck] = {}
        commands: list[JointCommand] = []
        bus.subscribe(keys.plan_ack, PlanAck, lambda _e, a: acks.__setitem__(a.plan_id, a))
        bus.subscribe(keys.joint_command, JointCommand, lambda _e, c: commands.append(c))
        states = bus.publisher(keys.robot_state, RobotState)

        def robot() -> None:  # standing, 100 Hz
            tick = 0
            while not stop.wait(0.01):
                tick += 1
                states.put(standing_robot_state(tick))

        threading.Thread(target=robot, daemon=True).start()
        wait_until(lambda: commands and gait.left is not None, 20, "the gait standing")
        # the walk-ready posture first (the CoM down to the walking height): from then on
        # the standing robot's command must not change whatever plans it is sent
        wait_until(lambda: gait.ready is None, 20, "the gait at the walking height")
        standing_from = len(commands)
        good = plan_from(gait.left, gait.right)
        bad = infeasible_plans(good)
        ids = {name: msgpack.unpackb(p, raw=False)["body"]["plan_id"] for name, p in bad.items()}
        for name, payload in bad.items():  # one at a time: a burst pushes older ones out
            daemons.session.put(keys.plan, payload)
            wait_until(lambda i=ids[name]: i in acks, 10, f"the ack of {name}")
        for name, plan_id in ids.items():
            assert not acks[plan_id].accepted, name
            assert acks[plan_id].reason, f"{name}: refused without a reason"
        reasons = {name: acks[i].reason for name, i in ids.items()}
        assert "height" in reasons["step too high"]
        assert "reach" in reasons["outside the capability (reach)"]
        assert "crossing" in reasons["feet crossing"]
        assert "start.left" in reasons["discontinuous start"]
        assert "swing" in reasons["swing not the gait's"]
        assert "t_ss" in reasons["timing not the gait's"]
        assert "invalid plan" in reasons["NaN"] and "invalid plan" in reasons["10^4 footsteps"]
        time.sleep(0.5)
        assert gait.stats["plans_accepted"] == 0
        standing = commands[standing_from:]
        hold = standing[0].positions
        assert len(standing) > 50 and all(np.array_equal(c.positions, hold)
                                          for c in standing), "the robot stood"
        assert gait.rejected_messages() >= len(bad)
        # the same robot then takes the good plan: the refusals were about the plans
        daemons.session.put(keys.plan, encode(good))
        wait_until(lambda: "good" in acks, 10, "the good plan's ack")
        assert acks["good"].accepted, acks["good"].reason
        print("refusals:", reasons)
    finally:
        stop.set()
        daemons.close()
