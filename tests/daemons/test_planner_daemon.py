"""The planning daemon on loopback: goal in, plan and reply out; garbage survives."""

import threading

import numpy as np
import pytest

from protocol import (
    ElevationMap,
    FootstepPlan,
    GaitState,
    Goal,
    Heartbeat,
    Keys,
    PlanAck,
    PlannerTree,
    Support,
)
from protocol.mapfile import save_map
from protocol.scenario import load_scenario
from runtime.bus import Bus
from runtime.client import send_goal
from runtime.config import load_config
from runtime.daemons.planner import PlannerDaemon, PlannerDaemonConfig
from runtime.service import BusConfig, open_session

from .conftest import free_port, wait_until

SCENARIO = "config/scenarios/obstacle-avoidance.toml"


@pytest.fixture
def planner_stack(tmp_path, run_service):
    scenario = load_scenario(SCENARIO)
    save_map(tmp_path / "map.npz", scenario.rasterise())
    port = free_port()
    config = load_config(PlannerDaemonConfig, "config/planner.toml", [
        "map_source=file", f"map_file={tmp_path / 'map.npz'}",
        f'bus.listen=["tcp/127.0.0.1:{port}"]', 'bus.zenoh_config=""',
        "planner.feasibility.flatness_tolerance=0.0", "ack_timeout_s=1.0"])
    daemon = PlannerDaemon(config)
    run_service(daemon)
    session = open_session(BusConfig(connect=(f"tcp/127.0.0.1:{port}",)))
    keys = Keys("nao")
    bus = Bus(session, keys, "test")
    wait_until(lambda: daemon.state_word == "ready", 20, "planner ready")
    yield scenario, daemon, session, keys, bus
    session.close()


def publish_feet(bus, keys, scenario, stop):
    """Stand in for the gait daemon: where its feet are, 50 Hz."""
    pub = bus.publisher(keys.gait_state, GaitState)
    x, y, yaw = scenario.start
    left = np.array([x, y + 0.055, 0.0, yaw])
    right = np.array([x, y - 0.055, 0.0, yaw])

    def loop():
        tick = 0
        while not stop.wait(0.02):
            tick += 1
            pub.put(GaitState(tick=tick, support=Support.DOUBLE, com=np.array([x, y, 0.22]),
                              zmp=np.array([x, y, 0.0]), left_foot=left, right_foot=right))

    thread = threading.Thread(target=loop, daemon=True)
    thread.start()
    return thread


def test_goal_is_planned_published_and_acknowledged(planner_stack):
    scenario, daemon, session, keys, bus = planner_stack
    plans: list[FootstepPlan] = []
    trees: list[PlannerTree] = []
    maps: list[ElevationMap] = []
    ack = bus.publisher(keys.plan_ack, PlanAck)

    def on_plan(_e, plan):
        plans.append(plan)
        ack.put(PlanAck(plan_id=plan.plan_id, accepted=True))  # the robot's answer

    bus.subscribe(keys.plan, FootstepPlan, on_plan)
    bus.subscribe(keys.planner_tree, PlannerTree, lambda _e, t: trees.append(t))
    bus.subscribe(keys.map, ElevationMap, lambda _e, m: maps.append(m))
    stop = threading.Event()
    publish_feet(bus, keys, scenario, stop)
    try:
        wait_until(lambda: daemon.gait_state.get() is not None, 10, "GaitState at the planner")
        gx, gy = scenario.goal_position
        reply = send_goal(session, keys, Goal(goal_id="g1", x=gx, y=gy, radius=0.1), 60.0)
    finally:
        stop.set()
    assert reply is not None and reply.accepted, reply
    assert reply.goal_id == "g1" and reply.steps > 0 and reply.tree_size > 0
    wait_until(lambda: plans and trees, 5, "plan and tree")
    plan = plans[-1]
    assert plan.plan_id == reply.plan_id and len(plan.footsteps) == reply.steps
    last = plan.footsteps[-1]
    other = [f for f in plan.footsteps if f.side != last.side][-1]
    mid = np.array([(last.x + other.x) / 2, (last.y + other.y) / 2])
    assert np.linalg.norm(mid - np.array(scenario.goal_position)) <= 0.1 + 1e-9
    platform = scenario.patches[0]
    for step in plan.footsteps:
        assert step.z == pytest.approx(0.0), "never on the platform"
    assert platform.height > 0.045
    assert trees[-1].plan_id == plan.plan_id and len(trees[-1].path) == len(plan.footsteps) + 1
    wait_until(lambda: maps, 5, "the map at 1 Hz")


def test_unacknowledged_plan_and_unknown_feet_are_refused(planner_stack):
    scenario, daemon, session, keys, bus = planner_stack
    reply = send_goal(session, keys, Goal(goal_id="g0", x=1.0, y=0.0), 20.0)
    assert reply is not None and not reply.accepted and "GaitState" in reply.reason
    stop = threading.Event()
    publish_feet(bus, keys, scenario, stop)
    try:
        wait_until(lambda: daemon.gait_state.get() is not None, 10, "GaitState")
        off_map = send_goal(session, keys, Goal(goal_id="g2", x=50.0, y=0.0), 20.0)
        assert off_map is not None and not off_map.accepted and "off the map" in off_map.reason
        gx, gy = scenario.goal_position
        silent = send_goal(session, keys, Goal(goal_id="g3", x=gx, y=gy), 30.0)
        assert silent is not None and not silent.accepted
        assert "did not acknowledge" in silent.reason
    finally:
        stop.set()


def test_malformed_messages_are_counted_not_fatal(planner_stack):
    _scenario, daemon, session, keys, bus = planner_stack
    for key in (keys.gait_state, keys.depth, keys.plan_ack):
        for payload in (b"", b"\x00garbage", b"\x81\xa4type\xa4Goal", bytes(range(256))):
            session.put(key, payload)
    replies = list(session.get(keys.goal, payload=b"not msgpack", timeout=10.0))
    assert replies and replies[0].ok is not None
    from protocol import GoalReply, decode

    answer = decode(replies[0].ok.payload.to_bytes())
    assert isinstance(answer, GoalReply) and not answer.accepted and "bad goal" in answer.reason
    heartbeats: list[Heartbeat] = []
    bus.subscribe(keys.heartbeat("planner"), Heartbeat, lambda _e, h: heartbeats.append(h))
    wait_until(lambda: any(h.counters.get("dropped.invalid", 0) >= 12 for h in heartbeats), 5,
               "drops counted in the heartbeat")
    assert daemon.state_word == "ready" and not daemon.stop_event.is_set()
