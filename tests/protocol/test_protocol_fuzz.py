"""Fuzzing the decoder: whatever the bytes, the only exception is ProtocolError.

More than 10^4 cases: random bytes, byte-level mutations of every golden
vector, and structural mutations (a random value inside a valid message
replaced by a value of another type or a hostile one).
"""

from __future__ import annotations

from pathlib import Path

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import protocol as p
from protocol.vectors import VECTOR_DIR

SEEDS = [path.read_bytes() for path in sorted(Path(VECTOR_DIR).glob("*.bin"))
         if not path.name.startswith("refused_")]

HOSTILE = [None, True, -1, 0, 2**63, 2**64 - 1, -(2**63), 1e308, float("nan"), float("inf"),
           "", "x" * 70_000, b"", b"\xff" * 9, [], [[[[]]]], {}, {"a": 1}, [1, 2, 3],
           ["uint16", [2**62, 2**62], b"ab"], ["float64", [-1], b""], ["uint16", [3], b"\0" * 6],
           msgpack.ExtType(5, b"abc")]

failures: list[str] = []


def _decode_only_protocol_error(data: bytes) -> bool:
    """Decode; return True when accepted. Any exception but a plain ProtocolError fails."""
    try:
        p.decode(data)
    except p.ProtocolError as error:
        assert not getattr(error, "internal", False), f"validator missed a case: {error}"
        assert error.field, f"error names no field: {error}"
        return False
    return True


def _mutate_bytes(rng: np.random.Generator, data: bytes) -> bytes:
    buf = bytearray(data)
    for _ in range(int(rng.integers(1, 4))):
        op = int(rng.integers(0, 5))
        i = int(rng.integers(0, len(buf))) if buf else 0
        if op == 0 and buf:  # flip a bit
            buf[i] ^= 1 << int(rng.integers(0, 8))
        elif op == 1 and buf:  # random byte
            buf[i] = int(rng.integers(0, 256))
        elif op == 2:  # truncate
            buf = buf[: int(rng.integers(0, len(buf) + 1))]
        elif op == 3:  # insert random bytes
            buf[i:i] = rng.bytes(int(rng.integers(1, 9)))
        elif buf:  # interesting msgpack marker bytes (lengths, ext, int64)
            buf[i] = int(rng.choice([0xC1, 0xC4, 0xC5, 0xC6, 0xCF, 0xD3, 0xDC, 0xDD, 0xDE,
                                     0xDF, 0xDB, 0xC7, 0xD4, 0xCB, 0x90, 0x80, 0xA0, 0xFF]))
    return bytes(buf)


def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _paths(value, (*prefix, key))
    elif isinstance(node, list):
        for index, value in enumerate(node):
            yield from _paths(value, (*prefix, index))


def _replace(node, path, value):
    if not path:
        return value
    node[path[0]] = _replace(node[path[0]], path[1:], value)
    return node


def test_random_bytes_raise_only_protocol_error():
    rng = np.random.default_rng(1)
    for _ in range(4000):
        data = rng.bytes(int(rng.integers(0, 64)))
        _decode_only_protocol_error(data)
    # Random msgpack-ish prefixes: a map header followed by noise.
    for _ in range(1000):
        data = bytes([0x86]) + rng.bytes(int(rng.integers(0, 64)))
        _decode_only_protocol_error(data)


def test_mutated_vectors_raise_only_protocol_error():
    rng = np.random.default_rng(2)
    accepted = 0
    for _ in range(6000):
        seed = SEEDS[int(rng.integers(0, len(SEEDS)))]
        accepted += _decode_only_protocol_error(_mutate_bytes(rng, seed))
    assert accepted < 6000  # the mutations do reach the validators


def test_structurally_mutated_messages_raise_only_protocol_error():
    rng = np.random.default_rng(3)
    refused = 0
    for _ in range(3000):
        raw = msgpack.unpackb(SEEDS[int(rng.integers(0, len(SEEDS)))])
        paths = list(_paths(raw))
        path = paths[int(rng.integers(0, len(paths)))]
        value = HOSTILE[int(rng.integers(0, len(HOSTILE)))]
        data = msgpack.packb(_replace(raw, path, value))
        refused += not _decode_only_protocol_error(data)
    assert refused > 1000


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=200))
def test_hypothesis_bytes_raise_only_protocol_error(data):
    _decode_only_protocol_error(data)


@pytest.mark.parametrize("data", [
    b"", b"\xc1", bytes(10_000), b"\x91" * 100_000,  # nesting deeper than msgpack's stack
    msgpack.packb({"version": [1, 0], "type": "Cancel", "seq": 1, "stamp_ns": 1,
                   "sender": "x", "body": {"plan_id": b"\xff\xfe"}}),
    b"\xa2\xff\xfe",  # invalid utf-8 string
    b"\xcf" + b"\xff" * 8,  # uint64 max as the whole message
    b"\xdd\xff\xff\xff\xff",  # array claiming 4G items
    b"\xc6\xff\xff\xff\xff",  # bin claiming 4 GiB
    msgpack.packb({"version": [1, 0], "type": "Cancel", "seq": 2**64 - 1, "stamp_ns": 2**63,
                   "sender": "x", "body": {}}),
], ids=["empty", "never-used", "zeros", "deep", "bin-as-str", "bad-utf8", "uint64",
        "huge-array", "huge-bin", "stamp-overflow"])
def test_hostile_inputs_are_protocol_errors(data):
    with pytest.raises(p.ProtocolError):
        p.decode(data)


@pytest.mark.parametrize("data", [None, 5, "text", [1, 2], object()])
def test_non_bytes_input_is_a_protocol_error(data):
    with pytest.raises(p.ProtocolError):
        p.decode(data)


ENCODE_HOSTILE = [*HOSTILE, object(), "left", np.float32(1.5), np.int64(7), np.nan,
                  np.zeros(3), np.zeros((2, 2)), np.zeros(4, np.float32), np.ones(4, np.uint16),
                  np.array(["a"]), [[1, 2], [3]], {"x": object()}, {1: 2}, [None], ("a", "b"),
                  np.array([1e40]), np.full((3, 4), 70000), p.FootPose(x=0, y=0, z=0, yaw=0)]


def test_encoding_hostile_field_values_raises_only_protocol_error():
    """Any value in any field: encode refuses it with ProtocolError or sends a valid message."""
    import copy
    import dataclasses

    from protocol.vectors import examples

    rng = np.random.default_rng(4)
    samples = [message for message, _ in examples().values()]
    sent = 0
    for _ in range(3000):
        message = copy.deepcopy(samples[int(rng.integers(0, len(samples)))])
        target = message
        if isinstance(message, p.FootstepPlan) and message.footsteps and rng.random() < 0.5:
            target = message.footsteps[int(rng.integers(0, len(message.footsteps)))]
        names = [f.name for f in dataclasses.fields(target)]
        setattr(target, names[int(rng.integers(0, len(names)))],
                ENCODE_HOSTILE[int(rng.integers(0, len(ENCODE_HOSTILE)))])
        try:
            data = p.encode(message, seq=0, stamp_ns=0, sender="fuzz")
        except p.ProtocolError:
            continue
        sent += 1
        decoded = p.decode(data)  # what encode accepts, decode accepts
        assert p.encode(decoded, seq=0, stamp_ns=0, sender="fuzz") == data
    assert 0 < sent < 3000
