"""Golden vectors: committed bytes decode to the committed values and re-encode identically."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import protocol as p
from protocol.jsonform import message_from_json, message_to_json
from protocol.vectors import VECTOR_DIR, compat_examples, examples, refused_examples

VECTORS = sorted(path.stem for path in Path(VECTOR_DIR).glob("*.bin"))
VALID = [name for name in VECTORS if not name.startswith(("compat_", "refused_"))]
COMPAT = [name for name in VECTORS if name.startswith("compat_")]
REFUSED = [name for name in VECTORS if name.startswith("refused_")]


def _load(name: str) -> tuple[bytes, dict]:
    data = (VECTOR_DIR / f"{name}.bin").read_bytes()
    doc = json.loads((VECTOR_DIR / f"{name}.json").read_text())
    return data, doc


def test_vectors_cover_every_message_type():
    covered = {json.loads((VECTOR_DIR / f"{name}.json").read_text())["envelope"]["type"]
               for name in VALID}
    assert covered == set(p.MESSAGE_TYPES)
    assert set(VECTORS) == set(examples()) | set(compat_examples()) | set(refused_examples())


@pytest.mark.parametrize("name", VALID)
def test_vector_decodes_to_its_json_and_reencodes_identically(name):
    data, doc = _load(name)
    envelope, message = p.decode_envelope(data)
    assert message_to_json(envelope, message) == doc
    expected_envelope, expected = message_from_json(doc)
    assert message == expected
    assert envelope == expected_envelope
    again = p.encode(message, seq=envelope.seq, stamp_ns=envelope.stamp_ns,
                     sender=envelope.sender)
    assert again == data
    assert p.encode(expected, seq=envelope.seq, stamp_ns=envelope.stamp_ns,
                    sender=envelope.sender) == data


@pytest.mark.parametrize("name", VALID)
def test_committed_vectors_match_the_generator(name):
    message, envelope = examples()[name]
    assert p.encode(message, **envelope) == (VECTOR_DIR / f"{name}.bin").read_bytes()


@pytest.mark.parametrize("name", COMPAT)
def test_newer_minor_vector_decodes_ignoring_unknown_fields(name):
    data, doc = _load(name)
    envelope, message = p.decode_envelope(data)
    assert envelope.minor > p.PROTOCOL_MINOR
    assert message_to_json(envelope, message) == doc
    like = compat_examples()[name][1]
    assert message == examples()[like][0]


@pytest.mark.parametrize("name", REFUSED)
def test_refused_vector_is_refused_naming_the_field(name):
    data, doc = _load(name)
    with pytest.raises(p.ProtocolError) as info:
        p.decode(data)
    assert type(info.value).__name__ == doc["error"]
    assert info.value.field == doc["field"]
