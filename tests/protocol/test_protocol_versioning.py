"""Versioning rules: another major version is refused, a newer minor is read."""

from __future__ import annotations

import os
import subprocess
import sys

import msgpack
import numpy as np
import pytest

import protocol as p


def _raw(message: p.Message) -> dict:
    return msgpack.unpackb(p.encode(message, seq=1, stamp_ns=2, sender="t"))


@pytest.mark.parametrize("major", [0, 2, 99])
def test_other_major_version_is_refused_with_version_error(major):
    raw = _raw(p.Cancel(plan_id="a"))
    raw["version"] = [major, 0]
    with pytest.raises(p.VersionError) as info:
        p.decode(msgpack.packb(raw))
    assert info.value.field == "version"
    assert str(major) in str(info.value)


def test_other_major_version_is_refused_before_its_body_is_read():
    raw = {"version": [2, 0], "type": "SomethingNew", "body": "anything"}
    with pytest.raises(p.VersionError):
        p.decode(msgpack.packb(raw))


@pytest.mark.parametrize("version", [None, "1.0", [1], [1, 0, 0], [True, 0], [1.0, 0]])
def test_malformed_version_is_a_protocol_error_not_a_version_error(version):
    raw = _raw(p.Cancel())
    raw["version"] = version
    with pytest.raises(p.ProtocolError) as info:
        p.decode(msgpack.packb(raw))
    assert not isinstance(info.value, p.VersionError)
    assert info.value.field == "version"


def test_newer_minor_with_unknown_fields_decodes_ignoring_them():
    plan = p.FootstepPlan(
        plan_id="p", start=p.Stance(left=p.FootPose(x=0, y=0.05, z=0, yaw=0),
                                    right=p.FootPose(x=0, y=-0.05, z=0, yaw=0)),
        footsteps=[p.Footstep(side=p.Side.LEFT, x=0.1, y=0.05, z=0.02, yaw=0.0,
                              swing_height=0.03, swing=np.zeros((2, 3)))])
    raw = _raw(plan)
    raw["version"] = [1, p.PROTOCOL_MINOR + 3]
    raw["route"] = "via-relay"
    raw["body"]["planner"] = {"name": "rrt*", "cost": 1.5}
    raw["body"]["footsteps"][0]["toe_angle"] = 0.1
    raw["body"]["start"]["left"]["pitch"] = 0.0
    envelope, decoded = p.decode_envelope(msgpack.packb(raw))
    assert envelope.minor == p.PROTOCOL_MINOR + 3
    assert decoded == plan


def test_missing_optional_fields_take_their_defaults():
    raw = _raw(p.ExecutionStatus(state=p.ExecutionState.IDLE))
    raw["body"] = {"state": "done"}
    status = p.decode(msgpack.packb(raw))
    assert status == p.ExecutionStatus(state=p.ExecutionState.DONE, plan_id="", step_index=-1)


def test_pure_python_msgpack_is_refused_at_import():
    env = dict(os.environ, MSGPACK_PUREPYTHON="1")
    result = subprocess.run([sys.executable, "-c", "import protocol"], env=env,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode != 0
    assert "C extension" in result.stderr
    assert "ImportError" in result.stderr
