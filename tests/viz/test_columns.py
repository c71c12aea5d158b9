"""Buffered states reach the recording as they were logged: every time, every value."""

import numpy as np
import pytest
import rerun as rr
import rerun.chunk as rr_chunk

from robot_sim import model as nao
from runtime.daemons.viz import ROBOT_URDF
from runtime.viz.columns import ColumnBuffer
from runtime.viz.rerun_log import FLUSH_TIMES, RerunLog
from runtime.viz.robot_model import RobotModel

STATES = 7  # [states] logged, flushed in two batches (4 + 3)


def _rows(path, entity: str) -> list[tuple[float, dict[str, list]]]:
    """(sim_time [s], {column suffix: value}) of every temporal row of ``entity``."""
    out = []
    for chunk in rr_chunk.RrdReader(path).store().stream():
        batch = chunk.to_record_batch()
        if batch.schema.metadata[b"rerun:entity_path"].decode() != entity:
            continue
        names = batch.schema.names
        if "sim_time" not in names:
            continue
        times = batch.column("sim_time").to_pylist()
        columns = {name.rsplit(":", 1)[-1]: batch.column(name).to_pylist() for name in names
                   if ":" in name}
        for i, t in enumerate(times):
            out.append((t.total_seconds(), {k: v[i] for k, v in columns.items()}))
    return sorted(out, key=lambda row: row[0])


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("columns") / "run.rrd"
    robot = RobotModel(ROBOT_URDF)
    log = RerunLog("test", path=path, robot=robot)
    names = list(nao.JOINT_NAMES)
    for k in range(STATES):
        log.set_time(0.02 * k)
        q = np.array(nao.STAND_POSTURE, dtype=np.float64)
        q[names.index("HeadYaw")] = 0.1 * k
        log.log_robot(np.array([0.01 * k, 0.0, 0.31]), np.array([0.0, 0.0, 0.0, 1.0]), names, q)
        log.log_gait(np.array([0.001 * k, 0.0, 0.25]), np.array([0.002 * k, 0.01, 0.0]),
                     np.array([0.0, 0.05, 0.0, 0.0]), np.array([0.1 * k, -0.05, 0.0, 0.2]))
        log.log_scalar("robot/imu_tilt_deg", 0.5 * k)
        if k == 3:
            assert log.flush() > 0  # the first four states out, as the bridge's timer does
    log.close()  # the rest
    return path, robot


def test_every_state_is_in_the_recording_at_its_time(recording):
    path, _robot = recording
    want = [round(0.02 * k, 9) for k in range(STATES)]
    com_x = _rows(path, "/plots/com/x")
    assert [round(t, 9) for t, _ in com_x] == want
    np.testing.assert_allclose([row["scalars"][0] for _, row in com_x],
                               [0.001 * k for k in range(STATES)])
    tilt = _rows(path, "/plots/robot/imu_tilt_deg")
    np.testing.assert_allclose([row["scalars"][0] for _, row in tilt],
                               [0.5 * k for k in range(STATES)])
    zmp = _rows(path, "/world/robot/zmp")
    np.testing.assert_allclose([row["positions"][0] for _, row in zmp],
                               [[0.002 * k, 0.01, 0.0] for k in range(STATES)], atol=1e-6)


def test_both_feet_are_one_row_at_each_time(recording):
    path, _robot = recording
    feet = _rows(path, "/world/robot/feet/footsteps")
    assert len(feet) == STATES
    last = feet[-1][1]
    assert len(last["centers"]) == 2  # left and right in one row
    np.testing.assert_allclose(last["centers"][1][:2], [0.1 * (STATES - 1), -0.05], atol=1e-6)
    half = 0.5 * 0.2
    np.testing.assert_allclose(last["quaternions"][1], [0, 0, np.sin(half), np.cos(half)],
                               atol=1e-6)


def test_the_robot_frames_at_each_time_are_the_states_own(recording):
    path, robot = recording
    rows = _rows(path, "/world/robot/joints")
    frames = 1 + len(robot.joints.child_frames)
    assert len(rows) == STATES * frames
    head = [(t, row) for t, row in rows if row["child_frame"][0] == "Head"]
    assert len(head) == STATES
    names = list(nao.JOINT_NAMES)
    for k, (_t, row) in enumerate(head):
        q = np.array(nao.STAND_POSTURE, dtype=np.float64)
        q[names.index("HeadYaw")] = 0.1 * k
        _, quaternion = robot.joints.transforms(robot.joints.values(names, q))
        i = robot.joints.child_frames.index("Head")
        np.testing.assert_allclose(row["quaternion"][0], quaternion[i], atol=1e-6)
    torso = [row for _t, row in rows if row["parent_frame"][0] == "tf#/world"]
    np.testing.assert_allclose([r["translation"][0][0] for r in torso],
                               [0.01 * k for k in range(STATES)], atol=1e-6)


def test_a_full_buffer_goes_out_by_itself(tmp_path):
    path = tmp_path / "full.rrd"
    log = RerunLog("test", path=path)
    for k in range(FLUSH_TIMES):
        log.set_time(0.01 * k)
        log.log_scalar("tick_ms", float(k))
    assert log.flush() == 0  # nothing left: the 50th value sent the batch
    log.close()
    assert len(_rows(path, "/plots/tick_ms")) == FLUSH_TIMES


def test_a_buffer_refuses_rows_of_another_shape():
    buffer = ColumnBuffer("world/feet", rr.Boxes3D.columns, instances_per_row=2)
    with pytest.raises(ValueError, match=r"world/feet\.centers: 3 entries at one time, expected 2"):
        buffer.add(0.0, centers=np.zeros((3, 3)))
    buffer.add(0.0, centers=np.zeros((2, 3)))
    with pytest.raises(ValueError, match="components"):
        buffer.add(0.1, half_sizes=np.zeros((2, 3)))
    assert len(buffer) == 1
    with pytest.raises(ValueError, match="fixed values"):
        ColumnBuffer("x", rr.Transform3D.columns, rows_per_time=2, fixed={"child_frame": ["a"]})
