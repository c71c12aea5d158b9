"""Every message survives encode -> decode unchanged, and re-encodes to the same bytes."""

from __future__ import annotations

import time

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from protocol_strategies import MESSAGES

import protocol as p
from protocol.messages import MESSAGE_TYPES


def test_every_message_type_has_a_strategy():
    assert set(MESSAGES) == set(MESSAGE_TYPES.values())


@pytest.mark.parametrize("cls", list(MESSAGES), ids=lambda cls: cls.TYPE)
def test_round_trip(cls):
    @settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
    @given(message=MESSAGES[cls], seq=st.integers(0, 2**64 - 1))
    def check(message, seq):
        data = p.encode(message, seq=seq, stamp_ns=123, sender="tester")
        envelope, decoded = p.decode_envelope(data)
        assert type(decoded) is cls
        assert decoded == message
        assert (envelope.major, envelope.minor) == (p.PROTOCOL_MAJOR, p.PROTOCOL_MINOR)
        assert (envelope.type, envelope.seq, envelope.stamp_ns, envelope.sender) == \
            (cls.TYPE, seq, 123, "tester")
        assert p.encode(decoded, seq=seq, stamp_ns=123, sender="tester") == data

    check()


def test_default_envelope_counts_up_and_stamps_now():
    before = time.time_ns()
    first = p.decode_envelope(p.encode(p.Cancel()))[0]
    second = p.decode_envelope(p.encode(p.Cancel()))[0]
    assert second.seq > first.seq
    assert before <= first.stamp_ns <= second.stamp_ns <= time.time_ns()
    assert first.sender == second.sender != ""
    assert first.version == p.PROTOCOL_VERSION
