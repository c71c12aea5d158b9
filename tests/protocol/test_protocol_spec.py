"""SPEC.md documents every message field exactly as the code validates it."""

from __future__ import annotations

from protocol import spec
from protocol.fields import schema_of
from protocol.keys import TOPICS
from protocol.messages import MESSAGE_TYPES


def test_spec_field_tables_are_up_to_date():
    text = spec.SPEC_PATH.read_text()
    assert spec.render(text) == text, "run: python -m protocol.spec"


def test_every_field_is_documented_with_a_meaning():
    for cls in (*MESSAGE_TYPES.values(), *spec.STRUCTS):
        docs = spec.attribute_docs(cls)
        missing = [s.name for s in schema_of(cls) if not docs.get(s.name)]
        assert not missing, f"{cls.__name__}: undocumented fields {missing}"


def test_spec_lists_every_key():
    text = spec.SPEC_PATH.read_text()
    for topic in TOPICS:
        assert f"| `{topic}" in text
