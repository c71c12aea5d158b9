"""Invalid messages are refused on both ends, with an error naming the field."""

from __future__ import annotations

import msgpack
import numpy as np
import pytest

import protocol as p
from protocol.mapfile import GridMap, load_map, save_map
from protocol.messages import MAX_FOOTSTEPS, MAX_IMAGE_SIDE


def stance() -> p.Stance:
    return p.Stance(left=p.FootPose(x=0.0, y=0.05, z=0.0, yaw=0.0),
                    right=p.FootPose(x=0.0, y=-0.05, z=0.0, yaw=0.0))


def step(**changes) -> p.Footstep:
    values = dict(side=p.Side.LEFT, x=0.1, y=0.05, z=0.0, yaw=0.0, swing_height=0.02,
                  swing=np.zeros((3, 3)))
    values.update(changes)
    return p.Footstep(**values)


def depth_frame(**changes) -> p.DepthFrame:
    values = dict(width=4, height=3, fx=500.0, fy=500.0, cx=2.0, cy=1.5,
                  depth=np.ones((3, 4), np.uint16), camera_position=np.zeros(3),
                  camera_orientation=np.array([0.0, 0.0, 0.0, 1.0]), capture_stamp_ns=1)
    values.update(changes)
    return p.DepthFrame(**values)


def raw_of(message: p.Message) -> dict:
    return msgpack.unpackb(p.encode(message, seq=0, stamp_ns=0, sender="t"))


@pytest.mark.parametrize(("message", "field"), [
    (p.FootstepPlan(plan_id="a", start=stance(), footsteps=[step(), step(z=float("nan"))]),
     "FootstepPlan.footsteps[1].z"),
    (p.FootstepPlan(plan_id="a", start=stance(), footsteps=[step(swing=np.zeros((3, 2)))]),
     "FootstepPlan.footsteps[0].swing"),
    (p.FootstepPlan(plan_id="a", start=stance(),
                    footsteps=[step(swing=np.full((2, 3), np.inf))]),
     "FootstepPlan.footsteps[0].swing"),
    (p.FootstepPlan(plan_id="a", start=stance(), footsteps=[step(side="middle")]),
     "FootstepPlan.footsteps[0].side"),
    (p.FootstepPlan(plan_id="", start=stance(), footsteps=[]), "FootstepPlan.plan_id"),
    (p.FootstepPlan(plan_id="a", start=stance(), footsteps=[], t_s=0.5),
     "FootstepPlan.t_s"),
    (p.FootstepPlan(plan_id="a", start=stance(), footsteps=[step()] * (MAX_FOOTSTEPS + 1)),
     "FootstepPlan.footsteps"),
    (depth_frame(depth=np.ones((4, 4), np.uint16)), "DepthFrame.depth"),
    (depth_frame(depth=np.ones((3, 4), np.float32)), "DepthFrame.depth"),
    (depth_frame(camera_orientation=np.array([0.0, 0.0, 0.0, 2.0])),
     "DepthFrame.camera_orientation"),
    (depth_frame(width=MAX_IMAGE_SIDE + 1), "DepthFrame.width"),
    (depth_frame(fx=-1.0), "DepthFrame.fx"),
    (depth_frame(capture_stamp_ns=-1), "DepthFrame.capture_stamp_ns"),
    (p.JointCommand(tick=0, joint_names=["a", "b"], positions=np.zeros(3)),
     "JointCommand.positions"),
    (p.JointCommand(tick=0, joint_names=["a", "a"], positions=np.zeros(2)),
     "JointCommand.joint_names"),
    (p.JointCommand(tick=-1, joint_names=[], positions=np.zeros(0)), "JointCommand.tick"),
    (p.JointCommand(tick=True, joint_names=[], positions=np.zeros(0)), "JointCommand.tick"),
    (p.JointCommand(tick=2**64, joint_names=[], positions=np.zeros(0)), "JointCommand.tick"),
    (p.ElevationMap(elevation=np.zeros((2, 2), np.float32), resolution=0.0, origin=[0, 0]),
     "ElevationMap.resolution"),
    (p.ElevationMap(elevation=np.full((2, 2), np.inf, np.float32), resolution=0.01,
                    origin=[0, 0]), "ElevationMap.elevation"),
    (p.ElevationMap(elevation=np.zeros((2, 2), np.float32), resolution=0.01, origin=[0, 0],
                    min=np.zeros((2, 3), np.float32)), "ElevationMap.min"),
    (p.ElevationMap(elevation=np.zeros((0, 2), np.float32), resolution=0.01, origin=[0, 0]),
     "ElevationMap.elevation"),
    (p.PlannerTree(midpoints=np.zeros((2, 4)), left_feet=np.zeros((2, 4)),
                   right_feet=np.zeros((2, 4)), parents=np.array([-1, 1], np.int32)),
     "PlannerTree.parents"),
    (p.PlannerTree(midpoints=np.zeros((2, 4)), left_feet=np.zeros((2, 4)),
                   right_feet=np.zeros((2, 4)), parents=np.array([-1, 0], np.int32),
                   path=np.array([0, 2], np.int32)), "PlannerTree.path"),
    (p.Heartbeat(sender="gait/1"), "Heartbeat.sender"),
    (p.Heartbeat(sender="gait", counters={"ticks": -1}), "Heartbeat.counters['ticks']"),
    (p.PlanAck(plan_id="x" * 65, accepted=True), "PlanAck.plan_id"),
    (p.Goal(x=0.0, y=0.0, radius=0.0), "Goal.radius"),
])
def test_encoding_an_invalid_message_names_the_field(message, field):
    with pytest.raises(p.ProtocolError) as info:
        p.encode(message)
    assert info.value.field == field
    assert str(info.value).startswith(field + ": ")


def test_encoding_refuses_bad_envelope_values_and_foreign_objects():
    with pytest.raises(p.ProtocolError, match="seq"):
        p.encode(p.Cancel(), seq=-1)
    with pytest.raises(p.ProtocolError, match="sender"):
        p.encode(p.Cancel(), sender="")
    with pytest.raises(p.ProtocolError, match="not a protocol message"):
        p.encode(stance())  # a nested structure is not a message


def test_decoding_refuses_a_depth_frame_larger_than_declared():
    raw = raw_of(depth_frame())
    raw["body"]["depth"] = ["uint16", [3, 4], bytes(3 * 4 * 2 + 2)]
    with pytest.raises(p.ProtocolError, match="needs 24") as info:
        p.decode(msgpack.packb(raw))
    assert info.value.field == "DepthFrame.depth"


@pytest.mark.parametrize(("path", "value", "field"), [
    (("body", "width"), 4.0, "DepthFrame.width"),
    (("body", "fx"), "500", "DepthFrame.fx"),
    (("body", "fx"), float("nan"), "DepthFrame.fx"),
    (("body", "camera_position"), [0.0, 0.0, 0.0], "DepthFrame.camera_position"),
    (("body", "camera_position"), ["float64", [3], bytes(16)], "DepthFrame.camera_position"),
    (("body", "depth"), ["uint16", [2, 2, 3], bytes(24)], "DepthFrame.depth"),
    (("body", "depth"), ["uint16", [3, 4], "text"], "DepthFrame.depth"),
    (("body",), [], "DepthFrame"),
    (("sender",), "", "sender"),
    (("seq",), -5, "seq"),
])
def test_decoding_refuses_wrong_types_naming_the_field(path, value, field):
    raw = raw_of(depth_frame())
    node = raw
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    with pytest.raises(p.ProtocolError) as info:
        p.decode(msgpack.packb(raw))
    assert info.value.field == field


def test_decoded_arrays_are_read_only_views_with_the_right_dtype():
    frame = p.decode(p.encode(depth_frame()))
    assert frame.depth.dtype == np.uint16 and frame.depth.shape == (3, 4)
    assert not frame.depth.flags.writeable
    metres = frame.depth_m()
    assert metres.dtype == np.float32 and np.allclose(metres, 1e-3)


def test_encoding_accepts_lists_and_safe_casts():
    frame = depth_frame(camera_position=[1, 2, 3], camera_orientation=(0, 0, 0, 1))
    decoded = p.decode(p.encode(frame))
    assert decoded.camera_position.dtype == np.float64
    assert decoded.camera_position.tolist() == [1.0, 2.0, 3.0]
    command = p.JointCommand(tick=0, joint_names=["a"], positions=np.array([1], np.int64))
    assert p.decode(p.encode(command)).positions.tolist() == [1.0]


def test_elevation_map_converts_to_and_from_grid_map(tmp_path):
    elevation = np.array([[0.0, np.nan], [0.02, 0.04]], np.float32)
    grid = GridMap(elevation=elevation, resolution=0.02, origin=np.array([-1.0, 0.5]),
                   variance=np.full((2, 2), 1e-4, np.float32), frame="map")
    message = p.ElevationMap.from_grid(grid)
    received = p.decode(p.encode(message)).to_grid()
    assert isinstance(received, GridMap)
    np.testing.assert_array_equal(received.elevation, elevation)
    assert received.resolution == 0.02 and received.origin.tolist() == [-1.0, 0.5]
    assert received.frame == "map" and received.min is None
    assert received.height_at(-0.99, 0.53) == pytest.approx(0.02)
    assert not received.elevation.flags.writeable  # shared with the received bytes
    writable = p.decode(p.encode(message)).to_grid(copy=True)
    writable.elevation[0, 0] = 1.0
    writable.variance[0, 0] = 1.0
    assert writable.origin.flags.writeable
    save_map(tmp_path / "m.npz", received)
    assert p.ElevationMap.from_grid(load_map(tmp_path / "m.npz")) == message


def test_zero_copy_encode_and_single_copy_decode():
    frame = depth_frame(width=640, height=480, depth=np.ones((480, 640), np.uint16))
    data = p.encode(frame)
    assert len(data) < 640 * 480 * 2 + 400  # the envelope adds a few hundred bytes at most
    decoded = p.decode(data)
    assert decoded.depth.base is not None  # a view on the one buffer msgpack produced


def test_large_array_encoding_is_plain_msgpack():
    """The one-copy path for large arrays writes exactly what msgpack itself would."""
    rng = np.random.default_rng(7)
    for h, w in [(480, 640), (100, 90), (256, 256), (4, 2048)]:
        frame = depth_frame(width=w, height=h,
                            depth=rng.integers(0, 4000, (h, w), dtype=np.uint16))
        data = p.encode(frame, seq=3, stamp_ns=4, sender="t")
        assert msgpack.packb(msgpack.unpackb(data)) == data
        assert p.decode(data) == frame
    elevation = rng.normal(size=(300, 300)).astype(np.float32)
    grid = p.ElevationMap(elevation=elevation, resolution=0.01, origin=[0, 0],
                          variance=np.abs(elevation), min=elevation - 1, max=None)
    data = p.encode(grid, seq=1, stamp_ns=1, sender="t")
    assert msgpack.packb(msgpack.unpackb(data)) == data
    assert p.decode(data) == grid
