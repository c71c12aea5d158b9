"""The Rerun bridge on loopback: what an operator opens is the robot, its plans and plots.

The bridge listens to a stand-in robot, gait and planner for one second of
robot time, then its recording is read back with Rerun's own reader
(``rerun.chunk.RrdReader``): entities, the ``sim_time`` timeline, the robot's
joint transforms, and the default blueprint.
"""

import threading
import time
import warnings

import numpy as np
import pyarrow as pa
import pytest
import rerun.chunk as rr_chunk

from protocol import (
    DepthFrame,
    ElevationMap,
    FootPose,
    Footstep,
    FootstepPlan,
    GaitState,
    Keys,
    PlannerTree,
    RobotState,
    Side,
    Stance,
    Support,
)
from protocol.scenario import load_scenario
from robot_sim import model as nao
from runtime.bus import Bus
from runtime.config import load_config
from runtime.daemons.viz import VizBridge, VizConfig
from runtime.service import BusConfig, open_session

from .conftest import free_port, wait_until

TICKS = 100  # 1 s of robot time at 100 Hz
DEPTH_EVERY = 3  # ticks between depth frames (33 Hz, above the bridge's 5 Hz)
DEPTH_SIZE = (120, 160)  # [px] height, width: small frames keep the test fast


def _column(batch: pa.RecordBatch, suffix: str) -> list:
    """The values of the column whose name ends with ``suffix`` (None if absent)."""
    for name in batch.schema.names:
        if name.endswith(suffix):
            return batch.column(name).to_pylist()
    return None


def _entity(batch: pa.RecordBatch) -> str:
    return batch.schema.metadata[b"rerun:entity_path"].decode()


def _timelines(batch: pa.RecordBatch) -> set[str]:
    return {f.name for f in batch.schema if (f.metadata or {}).get(b"rerun:kind") == b"index"}


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """Run the bridge against stand-in publishers; the recording's path and the bridge."""
    tmp = tmp_path_factory.mktemp("viz")
    port = free_port()
    config = load_config(VizConfig, "config/viz.toml", [
        f"recording={tmp / 'live.rrd'}", f'bus.listen=["tcp/127.0.0.1:{port}"]',
        'bus.zenoh_config=""', "viewer=none"])
    bridge = VizBridge(config)
    thread = threading.Thread(target=bridge.run, daemon=True)
    thread.start()
    session = open_session(BusConfig(connect=(f"tcp/127.0.0.1:{port}",)))
    try:
        wait_until(lambda: bridge.state_word == "ready", 20, "viz bridge ready")
        bus = Bus(session, Keys("nao"), "test")
        _publish_a_second(bus, bridge)
        sent_depth = TICKS // DEPTH_EVERY
        wait_until(lambda: bridge.b.counters["received.DepthFrame"]
                   + bridge.b.counters["skipped.depth"] >= sent_depth, 10, "depth frames in")
        counters = dict(bridge.b.counters)
    finally:
        bridge.request_stop("test over")
        thread.join(10.0)
        session.close()
    assert not thread.is_alive(), "the bridge did not stop"
    return tmp / "live.rrd", bridge, counters


def _joint_positions(tick: int) -> np.ndarray:
    q = np.array(nao.STAND_POSTURE, dtype=np.float64)
    q[list(nao.JOINT_NAMES).index("LShoulderRoll")] = 0.2 + 0.005 * tick  # the arm rises
    return q


def _publish_a_second(bus: Bus, bridge: VizBridge) -> None:
    keys = bus.keys
    state_pub = bus.publisher(keys.robot_state, RobotState)
    gait_pub = bus.publisher(keys.gait_state, GaitState)
    depth_pub = bus.publisher(keys.depth, DepthFrame)
    names = list(nao.JOINT_NAMES)

    def state(tick: int) -> RobotState:
        return RobotState(
            tick=tick, joint_names=names, joint_positions=_joint_positions(tick),
            joint_velocities=np.zeros(len(names)), base_position=np.array([0.0, 0.0, 0.31]),
            base_orientation=np.array([0.0, 0.0, 0.0, 1.0]),
            imu_orientation=np.array([0.0, 0.0, 0.0, 1.0]), imu_angular_velocity=np.zeros(3),
            imu_linear_acceleration=np.array([0.0, 0.0, 9.81]))

    # the subscriptions are up once a state gets through
    wait_until(lambda: (state_pub.put(state(0)), bridge.b.counters["received.RobotState"])[1],
               10, "first robot state through")
    scenario = load_scenario("config/scenarios/simple-staircase-4cm.toml")
    bus.publisher(keys.map, ElevationMap).put(ElevationMap.from_grid(scenario.rasterise()))
    start = Stance(left=FootPose(x=0.0, y=0.05, z=0.0, yaw=0.0),
                   right=FootPose(x=0.0, y=-0.05, z=0.0, yaw=0.0))
    swing = np.array([[0.0, -0.05, 0.0], [0.05, -0.05, 0.03], [0.1, -0.05, 0.0]])
    bus.publisher(keys.plan, FootstepPlan).put(FootstepPlan(
        plan_id="p1", start=start, footsteps=[Footstep(side=Side.RIGHT, x=0.1, y=-0.05, z=0.0,
                                                        yaw=0.0, swing_height=0.03, swing=swing)]))
    midpoints = np.array([[0.0, 0.0, 0.0, 0.0], [0.05, 0.0, 0.0, 0.0]])
    bus.publisher(keys.planner_tree, PlannerTree).put(PlannerTree(
        plan_id="p1", midpoints=midpoints, left_feet=midpoints, right_feet=midpoints,
        parents=np.array([-1, 0], dtype=np.int32)))
    height, width = DEPTH_SIZE
    depth = np.full(DEPTH_SIZE, 1500, dtype=np.uint16)
    for tick in range(1, TICKS + 1):
        state_pub.put(state(tick))
        gait_pub.put(GaitState(tick=tick, support=Support.DOUBLE,
                               com=np.array([0.001 * tick, 0.0, 0.25]),
                               zmp=np.array([0.001 * tick, 0.01, 0.0]),
                               left_foot=np.array([0.0, 0.05, 0.0, 0.0]),
                               right_foot=np.array([0.0, -0.05, 0.0, 0.0])))
        if tick % DEPTH_EVERY == 0:
            depth_pub.put(DepthFrame(
                width=width, height=height, fx=140.0, fy=140.0, cx=80.0, cy=60.0, depth=depth,
                camera_position=np.array([0.05, 0.0, 0.5]),
                camera_orientation=np.array([0.0, 0.0, 0.0, 1.0]), capture_stamp_ns=tick))
        time.sleep(0.002)  # the order of arrival is the order sent, at a robot's pace
    wait_until(lambda: bridge.b.counters["received.RobotState"] >= TICKS, 10, "states in")


def test_depth_frames_not_due_are_never_decoded(recording):
    _path, _bridge, counters = recording
    sent = TICKS // DEPTH_EVERY
    decoded = counters["received.DepthFrame"]
    assert 3 <= decoded <= 8, counters  # 5 Hz of 1 s, give or take arrival order
    assert counters["skipped.depth"] == sent - decoded


def test_the_recording_holds_the_robot_model_its_plans_and_plots(recording):
    path, _bridge, _counters = recording
    reader = rr_chunk.RrdReader(path)
    entities = {_entity(chunk.to_record_batch()) for chunk in reader.store().stream()}
    for entity in ("/world/NaoH25V50", "/world/robot/joints", "/world/map",
                   "/world/plan/footsteps", "/world/plan/swing", "/world/planner/tree",
                   "/world/robot/com", "/world/robot/zmp", "/world/camera/image/depth",
                   "/plots/com/x", "/plots/com/y", "/plots/com/z", "/plots/zmp/x",
                   "/plots/zmp/y", "/plots/zmp/z", "/log", "/tf_static"):
        assert entity in entities, f"{entity} missing"
    assert any(e.startswith("/world/NaoH25V50/visual_geometries/") for e in entities)


def test_everything_that_changes_is_on_the_sim_time_timeline(recording):
    path, _bridge, _counters = recording
    temporal = [chunk.to_record_batch() for chunk in rr_chunk.RrdReader(path).store().stream()]
    temporal = [b for b in temporal if _timelines(b)]
    assert temporal
    for batch in temporal:
        assert "sim_time" in _timelines(batch), _entity(batch)
    com_times = sorted(t.total_seconds() for b in temporal if _entity(b) == "/plots/com/x"
                       for t in _column(b, "sim_time"))
    assert len(com_times) >= 20  # at most 50 Hz of robot time, decimated as they arrive
    assert 0.9 <= com_times[-1] <= 1.0  # [s] the robot's clock, not the wall's


def test_the_robot_moves_by_its_joint_transforms(recording):
    path, bridge, _counters = recording
    rows = []  # (sim_time [ns], child frame, translation, quaternion)
    for chunk in rr_chunk.RrdReader(path).store().stream():
        batch = chunk.to_record_batch()
        if _entity(batch) != "/world/robot/joints":
            continue
        for t, child, parent, xyz, quat in zip(
                _column(batch, "sim_time"), _column(batch, "Transform3D:child_frame"),
                _column(batch, "Transform3D:parent_frame"), _column(batch, ":translation"),
                _column(batch, ":quaternion"), strict=True):
            rows.append((t.total_seconds(), child[0], parent[0], np.array(xyz[0]),
                         np.array(quat[0])))
    frames = {child for _t, child, _p, _x, _q in rows}
    assert {"torso", "LBicep", "RThigh", "Head"} <= frames, frames
    torso = [r for r in rows if r[1] == "torso"]
    assert torso and all(r[2] == "tf#/world" for r in torso)
    np.testing.assert_allclose(torso[-1][3], [0.0, 0.0, 0.31], atol=1e-6)
    # the left arm's roll joint at the last logged state, as Rerun's own URDF joint computes it
    last_time = max(r[0] for r in rows)
    joint = bridge.robot.tree.get_joint_by_name("LShoulderRoll")
    tick = round(last_time / 0.01)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        want = joint.compute_transform(
            float(_joint_positions(tick)[list(nao.JOINT_NAMES).index("LShoulderRoll")]))
    want_q = np.array(pa.array(want.quaternion.as_arrow_array()).to_pylist()[0])
    got = [r for r in rows if r[0] == last_time and r[1] == joint.child_link]
    assert got, f"no transform of {joint.child_link} at the last state"
    assert min(np.abs(got[0][4] - want_q).max(), np.abs(got[0][4] + want_q).max()) < 1e-5


def test_the_default_blueprint_shows_world_depth_and_com_zmp_plots(recording):
    path, _bridge, _counters = recording
    reader = rr_chunk.RrdReader(path)
    assert reader.blueprints(), "no blueprint in the recording"
    views: dict[str, dict] = {}
    queries: dict[str, list] = {}
    timeline = None
    for chunk in reader.store(store=reader.blueprints()[0]).stream():
        batch = chunk.to_record_batch()
        entity = _entity(batch)
        if entity.startswith("/view/") and entity.count("/") == 2:
            views[entity] = {"kind": _column(batch, "class_identifier")[-1][0],
                             "name": _column(batch, "display_name")[-1][0],
                             "origin": _column(batch, "space_origin")[-1][0]}
        elif entity.endswith("/ViewContents"):
            queries[entity.rsplit("/", 1)[0]] = _column(batch, "ViewContents:query")[-1]
        elif entity == "/time_panel":
            timeline = _column(batch, "TimePanelBlueprint:timeline")[-1][0]
    by_name = {v["name"]: (view, v) for view, v in views.items()}
    world_view, world = by_name["World"]
    assert world["kind"] == "3D" and world["origin"] == "/world"
    assert "- /world/NaoH25V50/collision_geometries/**" in queries[world_view]
    assert by_name["Depth camera"][1]["kind"] == "2D"
    assert by_name["Depth camera"][1]["origin"] == "/world/camera/image"
    for axis in "xyz":
        view, plot = by_name[f"CoM and ZMP {axis} [m]"]
        assert plot["kind"] == "TimeSeries"
        assert set(queries[view]) >= {f"/plots/com/{axis}", f"/plots/zmp/{axis}"}
    assert by_name["Events"][1]["kind"] == "TextLog"
    assert timeline == "sim_time"
