"""The render worker: frames from the child process, handed over in shared memory."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from protocol.scenario import load_scenario
from robot_sim import model
from robot_sim.camera import XtionCamera
from robot_sim.estimator import LegOdometry, matrix_quaternion
from robot_sim.render_worker import FrameSlots, MirrorWorld, RenderRequest, RenderWorker

SCENARIOS = Path(__file__).resolve().parents[2] / "config" / "scenarios"
LEVEL = np.array([0.0, 0.0, 0.0, 1.0])
TIMEOUT = 30.0  # [s] one frame on a loaded 2-core host, generously


def _request(scenario, frame_id: int, head_yaw: float) -> RenderRequest:
    q = model.STAND_POSTURE.copy()
    q[model.joint_index("HeadYaw")] = head_yaw
    odometry = LegOdometry.at_start(scenario)
    camera = odometry.update(q, LEVEL, {"left": 50.0, "right": 50.0})
    return RenderRequest(frame_id=frame_id, base_position=odometry.torso.position,
                         base_quaternion=matrix_quaternion(odometry.torso.rotation), q=q,
                         camera_position=camera.position, camera_rotation=camera.rotation)


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(SCENARIOS / "stair-climbing-unknown.toml")


def test_worker_frames_are_the_mirror_worlds_own_and_the_previous_one_stays_intact(scenario):
    camera = XtionCamera(resolution="qvga", seed=3)
    requests = [_request(scenario, i + 1, yaw) for i, yaw in enumerate((0.0, 0.4, -0.4))]
    reference = MirrorWorld(scenario, XtionCamera(resolution="qvga", seed=3))
    try:
        expected = [reference.render(r).copy() for r in requests]
    finally:
        reference.close()
    assert not np.array_equal(expected[0], expected[1])  # the head turned: another view
    worker = RenderWorker(scenario, camera)
    segment = f"/dev/shm/{worker.slots.name.lstrip('/')}"
    try:
        held = []
        for request, image in zip(requests, expected, strict=True):
            worker.request(request)
            assert worker.busy
            result = worker.poll(TIMEOUT)
            assert result is not None and not worker.busy
            frame_id, depth = result
            assert frame_id == request.frame_id
            assert depth.dtype == np.uint16 and depth.shape == (240, 320)
            assert not depth.flags.writeable  # the worker's buffer, not the caller's
            np.testing.assert_array_equal(depth, image)  # same seed sequence, same frames
            if held:  # the frame before is still what it was while this one rendered
                np.testing.assert_array_equal(held[-1][1], held[-1][0])
            held.append((image, depth))
        assert worker.poll(0.0) is None  # nothing in flight
        assert os.path.exists(segment)
    finally:
        worker.close()
    assert not worker.process.is_alive()
    assert not os.path.exists(segment)  # the shared segment is gone with the worker


def test_frame_slots_refuse_a_frame_of_another_size():
    slots = FrameSlots((4, 6))
    try:
        with pytest.raises(ValueError, match="frame 7 is \\(6, 4\\)"):
            slots.write(7, np.zeros((6, 4), dtype=np.uint16))
        assert slots.write(7, np.full((4, 6), 9, dtype=np.uint16)) == 1
        assert slots.image(1).max() == 9 and slots.image(0).max() == 0
    finally:
        slots.close()
        slots.close()  # twice: harmless
