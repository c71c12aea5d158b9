"""The planning daemon on loopback: goal in, plan and reply out; garbage survives."""

import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from protocol import (
    DepthFrame,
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
    # a cold numba cache compiles every kernel first: 74-86 s measured at load 8-12
    wait_until(lambda: daemon.state_word == "ready", 120, "planner ready")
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


# -- cold start: a fresh copy, an empty numba cache ------------------------------------------

REPO = Path(__file__).resolve().parents[2]


def floor_frame(camera_height: float, look_at_x: float, stamp_ns: int) -> DepthFrame:
    """A small depth image of a flat floor (z = 0) from a camera at the origin, ``camera_height`` up."""
    from scipy.spatial.transform import Rotation

    from runtime.mapping.projection import CameraIntrinsics, CameraPose

    intr = CameraIntrinsics.xtion_vga().scaled(320, 240)
    pose = CameraPose.looking_at([0.0, 0.0, camera_height], [look_at_x, 0.0, 0.0])
    v, u = np.mgrid[0:intr.height, 0:intr.width]
    rays = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones(u.shape)], -1)
    drop = -(rays @ pose.rotation.T)[..., 2]
    depth = np.where(drop > 1e-3, camera_height / np.maximum(drop, 1e-3), 0.0)
    depth_mm = np.where(depth < 4.0, np.round(1e3 * depth), 0).astype(np.uint16)
    return DepthFrame(width=intr.width, height=intr.height, fx=intr.fx, fy=intr.fy, cx=intr.cx,
                      cy=intr.cy, depth=depth_mm, camera_position=pose.translation.copy(),
                      camera_orientation=Rotation.from_matrix(pose.rotation).as_quat(),
                      capture_stamp_ns=stamp_ns)


def test_cold_start_first_plan_compiles_nothing_and_is_the_warm_plan(tmp_path):
    """A fresh copy with an empty numba cache: the first real plan (map from depth) is planned
    with nothing left to compile after READY, within its budget, and equals the plan the same
    configuration makes in-process on the same map."""
    copy = tmp_path / "stairs"
    for name in ("protocol", "runtime", "config"):
        shutil.copytree(REPO / name, copy / name,
                        ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc"))
    port = free_port()
    env = {**os.environ, "PYTHONPATH": str(copy), "NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    env.pop("NOTIFY_SOCKET", None)
    overrides = [f'bus.listen=["tcp/127.0.0.1:{port}"]', 'bus.zenoh_config=""', "min_frames=3",
                 "camera_pose=frame",  # synthetic frames: no robot, the pose they carry
                 "ack_timeout_s=5.0"]
    argv = [sys.executable, "-c", "import sys; from runtime.cli import main; sys.exit(main())",
            "daemon", "planner", "--config", str(copy / "config" / "planner.toml")]
    for item in overrides:
        argv += ["--set", item]
    log = open(tmp_path / "planner.log", "wb")
    daemon = subprocess.Popen(argv, cwd=copy, env=env, stdout=log, stderr=subprocess.STDOUT)
    session = None
    try:
        session = open_session(BusConfig(connect=(f"tcp/127.0.0.1:{port}",)))
        keys = Keys("nao")
        bus = Bus(session, keys, "test")
        heartbeats: list[Heartbeat] = []
        maps: list[ElevationMap] = []
        plans: list[FootstepPlan] = []
        ack = bus.publisher(keys.plan_ack, PlanAck)

        def on_plan(_e, plan):
            plans.append(plan)
            ack.put(PlanAck(plan_id=plan.plan_id, accepted=True))

        bus.subscribe(keys.heartbeat("planner"), Heartbeat, lambda _e, h: heartbeats.append(h))
        bus.subscribe(keys.map, ElevationMap, lambda _e, m: maps.append(m))
        bus.subscribe(keys.plan, FootstepPlan, on_plan)
        # compiling everything from nothing takes 10-30 s on two shared cores
        wait_until(lambda: heartbeats or daemon.poll() is not None, 240, "planner READY")
        assert daemon.poll() is None, (tmp_path / "planner.log").read_text()
        depth = bus.publisher(keys.depth, DepthFrame)
        stop = threading.Event()
        scenario = load_scenario(SCENARIO)  # only its start stance: the floor is flat
        publish_feet(bus, keys, scenario, stop)
        try:
            for k in range(6):
                depth.put(floor_frame(0.5, 0.3, 1_000_000_000 + k * 100_000_000))
                time.sleep(0.1)
            # the map settles once the frames stop: plan on a map the test can read back
            wait_until(lambda: len(maps) >= 2 and np.array_equal(
                maps[-1].elevation, maps[-2].elevation, equal_nan=True), 20, "a steady map")
            reply = send_goal(session, keys, Goal(goal_id="cold", x=0.45, y=0.0, radius=0.1),
                              60.0)
        finally:
            stop.set()
        assert reply is not None and reply.accepted, reply
        wait_until(lambda: plans, 5, "the plan")
        wait_until(lambda: heartbeats[-1].counters.get("plans", 0) >= 1, 5, "counters")
        counters = heartbeats[-1].counters
        assert counters.get("jit_after_ready", 0) == 0, (tmp_path / "planner.log").read_text()
        config = load_config(PlannerDaemonConfig, "config/planner.toml")
        # within its budget: the counted budget ran out, not the wall-clock safety cap (the
        # daemon counts and logs a cut plan)
        assert counters.get("plans_capped", 0) == 0
        assert reply.planning_time_ms < 1e3 * config.planner.anytime.time_cap
        # the same plan as a warm planner makes on that map (safe zone filled as the daemon does)
        from runtime.mapping.safe_zone import apply_safe_zone
        from runtime.planning import Planner
        from runtime.planning.model import FootPose, Stance
        from runtime.planning.model import Goal as PlanGoal

        x, y, yaw = scenario.start
        left, right = [x, y + 0.055, 0.0, yaw], [x, y - 0.055, 0.0, yaw]
        grid = apply_safe_zone(maps[-1].to_grid(), left, right, config.mapping.safe_zone)
        from runtime.capability import load_capability, resolve

        capability = load_capability(resolve(config.planner.capability, "config"))
        planner = Planner(grid, config.planner, capability)
        start = Stance(FootPose(*left), FootPose(*right), support=config.planner.rrt.first_support)
        warm = planner.plan(start, PlanGoal(0.45, 0.0, 0.1), seed=config.seed)
        assert warm.ok
        cold = plans[-1].footsteps
        assert [str(s.side) for s in cold] == [s.side for s in warm.footsteps]
        np.testing.assert_allclose([(s.x, s.y, s.z, s.yaw) for s in cold],
                                   [(s.x, s.y, s.z, s.yaw) for s in warm.footsteps], atol=1e-9)
    finally:
        if session is not None:
            session.close()
        daemon.terminate()
        try:
            daemon.wait(10)
        except subprocess.TimeoutExpired:
            daemon.kill()
            daemon.wait(5)
        log.close()


# -- depth frames placed by the robot's own pose estimate -------------------------------------


def test_depth_frames_are_placed_by_the_base_pose_at_their_capture_stamp(tmp_path, run_service):
    """The frame's own camera pose is wrong by 20 cm; the planner places it by the gait's
    BasePose at the frame's capture tick (through the head joints of that tick's RobotState):
    the floor comes out at z = 0 where the camera really looked."""
    from protocol import RobotState
    from protocol.messages import BasePose
    from robot_sim import model
    from runtime.estimation.body_frames import BodyFrames, Placement, in_world
    from runtime.mapping.projection import CameraIntrinsics, CameraPose

    port = free_port()
    config = load_config(PlannerDaemonConfig, "config/planner.toml", [
        f'bus.listen=["tcp/127.0.0.1:{port}"]', 'bus.zenoh_config=""',
        "mapping.motion=world-fixed"])
    assert config.camera_pose == "base_pose"
    daemon = PlannerDaemon(config)
    run_service(daemon)
    session = open_session(BusConfig(connect=(f"tcp/127.0.0.1:{port}",)))
    try:
        keys = Keys("nao")
        bus = Bus(session, keys, "test")
        wait_until(lambda: daemon.state_word == "ready", 120, "planner ready")
        q = model.STAND_POSTURE.copy()
        q[model.JOINT_NAMES.index("HeadPitch")] = 0.45  # look down at the floor ahead
        torso = Placement(np.array([0.3, -0.2, 0.33]), np.eye(3))
        truth = in_world(torso, BodyFrames().torso_frames(q)["camera"])
        intr = CameraIntrinsics.xtion_vga().scaled(320, 240)
        v, u = np.mgrid[0:intr.height, 0:intr.width]
        rays = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones(u.shape)], -1)
        drop = -(rays @ truth.rotation.T)[..., 2]
        depth = np.where(drop > 1e-3, truth.position[2] / np.maximum(drop, 1e-3), 0.0)
        depth_mm = np.where(depth < 3.0, np.round(1e3 * depth), 0).astype(np.uint16)
        wrong = CameraPose(truth.rotation, truth.position + np.array([0.2, 0.0, 0.2]))
        pose_pub = bus.publisher(keys.base_pose, BasePose)
        state_pub = bus.publisher(keys.robot_state, RobotState)
        depth_pub = bus.publisher(keys.depth, DepthFrame)
        zero3 = np.zeros(3)
        for tick in range(1, 60):
            pose_pub.put(BasePose(tick=tick, position=torso.position,
                                  orientation=np.array([0.0, 0.0, 0.0, 1.0]),
                                  covariance=np.eye(6) * 1e-6))
            state_pub.put(RobotState(
                tick=tick, joint_names=list(model.JOINT_NAMES), joint_positions=q,
                joint_velocities=np.zeros(len(q)), base_position=zero3,
                base_orientation=np.array([0.0, 0.0, 0.0, 1.0]),
                imu_orientation=np.array([0.0, 0.0, 0.0, 1.0]), imu_angular_velocity=zero3,
                imu_linear_acceleration=np.array([0.0, 0.0, 9.81])))
            if tick % 5 == 0:
                time.sleep(0.03)  # the poses reach the planner before the frame of their tick
                depth_pub.put(DepthFrame(
                    width=intr.width, height=intr.height, fx=intr.fx, fy=intr.fy, cx=intr.cx,
                    cy=intr.cy, depth=depth_mm, camera_position=wrong.translation,
                    camera_orientation=np.array([*_quat_xyzw(wrong.rotation)]),
                    capture_stamp_ns=tick * 10_000_000))
            time.sleep(0.005)
        wait_until(lambda: daemon.stats["frames_fused"] >= 5, 10, "frames fused")
        grid = daemon.current_map()
        assert grid is not None
        known = np.isfinite(grid.elevation)
        assert known.sum() > 1000
        assert abs(float(np.nanmedian(grid.elevation))) < 0.005  # the floor, not 20 cm up
        _ys, xs = np.nonzero(known)
        seen_x = grid.origin[0] + grid.resolution * (float(np.median(xs)) + 0.5)
        # the camera looks ahead of where the estimate puts it, not of the frame's pose
        assert torso.position[0] < seen_x < torso.position[0] + 1.5
    finally:
        session.close()


def _quat_xyzw(rotation):
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(rotation).as_quat()
