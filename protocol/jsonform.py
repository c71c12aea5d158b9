"""JSON view of messages: what the golden vectors' ``.json`` files hold (SPEC.md, "Vectors").

A message becomes a JSON object with one key per field, in declaration order:

- scalars as JSON numbers, booleans, strings; enums as their string value;
  ``None`` as ``null``;
- nested structures as objects, lists as arrays;
- numeric arrays as ``{"dtype": "uint16", "shape": [2, 3], "values": [[...], ...]}``
  with NaN written as ``null``.

``message_from_json`` reads it back, so that a vector's JSON can be compared
with (and re-encoded to) its bytes.
"""

from __future__ import annotations

import enum
import math
from typing import Any

import numpy as np

from protocol.codec import Envelope
from protocol.errors import ProtocolError
from protocol.fields import (
    WIRE_DTYPES,
    Array,
    Counters,
    Kind,
    ListOf,
    Nullable,
    Struct,
    schema_of,
)
from protocol.messages import MESSAGE_TYPES, Message


def _nan_to_none(values: Any) -> Any:
    if isinstance(values, list):
        return [_nan_to_none(v) for v in values]
    if isinstance(values, float) and math.isnan(values):
        return None
    return values


def _none_to_nan(values: Any) -> Any:
    if isinstance(values, list):
        return [_none_to_nan(v) for v in values]
    return math.nan if values is None else values


def _to_json(kind: Kind, value: Any) -> Any:
    if value is None:
        return None
    if isinstance(kind, Nullable):
        return _to_json(kind.inner, value)
    if isinstance(kind, Array):
        array = np.asarray(value, dtype=kind.dtype)
        return {"dtype": kind.dtype_name, "shape": list(array.shape),
                "values": _nan_to_none(array.tolist())}
    if isinstance(kind, Struct):
        return struct_to_json(value)
    if isinstance(kind, ListOf):
        return [_to_json(kind.inner, item) for item in value]
    if isinstance(kind, Counters):
        return dict(value)
    if isinstance(value, enum.Enum):
        return value.value
    return value


def _from_json(kind: Kind, value: Any, where: str) -> Any:
    if value is None:
        return None
    if isinstance(kind, Nullable):
        return _from_json(kind.inner, value, where)
    if isinstance(kind, Array):
        if not isinstance(value, dict) or value.get("dtype") != kind.dtype_name:
            raise ProtocolError(f"must be an array object of dtype {kind.dtype_name}",
                                field=where)
        shape = tuple(value["shape"])
        array = np.array(_none_to_nan(value["values"]), dtype=WIRE_DTYPES[kind.dtype_name])
        return array.reshape(shape)
    if isinstance(kind, Struct):
        return struct_from_json(kind.cls, value, where)
    if isinstance(kind, ListOf):
        return [_from_json(kind.inner, item, f"{where}[{i}]") for i, item in enumerate(value)]
    return kind.from_wire(value, where)


def struct_to_json(value: Any) -> dict[str, Any]:
    """JSON object of a schema dataclass (fields in declaration order)."""
    return {spec.name: _to_json(spec.kind, getattr(value, spec.name))
            for spec in schema_of(type(value))}


def struct_from_json(cls: type[Any], doc: Any, where: str) -> Any:
    """Schema dataclass from its JSON object (missing optional fields take defaults)."""
    if not isinstance(doc, dict):
        raise ProtocolError("must be an object", field=where)
    values = {}
    for spec in schema_of(cls):
        if spec.name in doc:
            values[spec.name] = _from_json(spec.kind, doc[spec.name], f"{where}.{spec.name}")
        elif spec.required:
            raise ProtocolError("missing", field=f"{where}.{spec.name}")
        else:
            values[spec.name] = spec.default_value()
    return cls(**values)


def envelope_to_json(envelope: Envelope) -> dict[str, Any]:
    """JSON object of an envelope."""
    return {"version": [envelope.major, envelope.minor], "type": envelope.type,
            "seq": envelope.seq, "stamp_ns": envelope.stamp_ns, "sender": envelope.sender}


def message_to_json(envelope: Envelope, message: Message) -> dict[str, Any]:
    """``{"envelope": {...}, "body": {...}}`` of a decoded message."""
    return {"envelope": envelope_to_json(envelope), "body": struct_to_json(message)}


def message_from_json(doc: dict[str, Any]) -> tuple[Envelope, Message]:
    """Envelope and message from ``message_to_json``'s output."""
    env = doc["envelope"]
    cls = MESSAGE_TYPES[env["type"]]
    major, minor = env["version"]
    envelope = Envelope(major=major, minor=minor, type=env["type"], seq=env["seq"],
                        stamp_ns=env["stamp_ns"], sender=env["sender"])
    return envelope, struct_from_json(cls, doc["body"], cls.TYPE)
