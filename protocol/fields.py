"""The wire schema: container kinds and how a message's fields are declared and walked.

Every message field declares one kind (see ``protocol.messages``) with :func:`wire`.
A kind turns a Python value into its msgpack form (``to_wire``) and back
(``from_wire``), checking type, range, shape, dtype and size on both ways. Every
failure is a :class:`~protocol.errors.ProtocolError` whose ``field`` is the
dotted path of the offending value (``FootstepPlan.footsteps[3].swing``), so that
a receiver can log one line that names the problem.

Scalar kinds are ``protocol.scalar_kinds``', the array kind ``protocol.array_kind``'s;
here are the containers (``Nullable``, ``ListOf``, ``Counters``, ``Struct``) and the
schema (:func:`wire`, :func:`schema_of`, :func:`struct_to_wire`,
:func:`struct_from_wire`). Every kind is importable from here.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

from protocol.array_kind import WIRE_DTYPES, Array
from protocol.checks import type_name
from protocol.errors import ProtocolError
from protocol.scalar_kinds import (
    INT64_MAX,
    INT64_MIN,
    MAX_STR_LEN,
    UINT32_MAX,
    UINT64_MAX,
    Bool,
    Choice,
    Float,
    Int,
    Kind,
    Str,
    is_key_chunk,
)


class Nullable(Kind):
    """``None`` (msgpack nil) or a value of the inner kind."""

    def __init__(self, inner: Kind) -> None:
        self.inner = inner

    def to_wire(self, value: Any, where: str) -> Any:
        """Nil for ``None``, otherwise the inner kind's form."""
        return None if value is None else self.inner.to_wire(value, where)

    def from_wire(self, raw: Any, where: str) -> Any:
        """``None`` for nil, otherwise the inner kind's value."""
        return None if raw is None else self.inner.from_wire(raw, where)

    def describe(self) -> str:
        """One-line wire description."""
        return f"nil or {self.inner.describe()}"


class ListOf(Kind):
    """A msgpack array of at most ``max_len`` items of one kind."""

    def __init__(self, inner: Kind, *, max_len: int) -> None:
        self.inner, self.max_len = inner, max_len

    def _items(self, value: Any, where: str) -> list[Any]:
        if not isinstance(value, list | tuple):
            raise ProtocolError(f"must be a list, got {type_name(value)}", field=where)
        if len(value) > self.max_len:
            raise ProtocolError(f"{len(value)} items exceed the limit of {self.max_len}",
                                field=where)
        return list(value)

    def to_wire(self, value: Any, where: str) -> list[Any]:
        """Each item in its inner form."""
        to_wire = self.inner.to_wire
        return [to_wire(item, f"{where}[{i}]") for i, item in enumerate(self._items(value, where))]

    def from_wire(self, raw: Any, where: str) -> list[Any]:
        """Each item in its Python form."""
        if not isinstance(raw, list):
            raise ProtocolError(f"must be a list, got {type_name(raw)}", field=where)
        from_wire = self.inner.from_wire
        return [from_wire(item, f"{where}[{i}]") for i, item in enumerate(self._items(raw, where))]

    def describe(self) -> str:
        """One-line wire description."""
        return f"list (<= {self.max_len}) of {self.inner.describe()}"


class Counters(Kind):
    """A map of string keys to non-negative integers (e.g. heartbeat counters)."""

    def __init__(self, *, max_len: int, key_len: int = 64) -> None:
        self.max_len, self.keys, self.values = max_len, Str(max_len=key_len, non_empty=True), \
            Int(ge=0, le=UINT64_MAX)

    def _check(self, value: Any, where: str) -> dict[str, int]:
        if not isinstance(value, dict):
            raise ProtocolError(f"must be a map, got {type_name(value)}", field=where)
        if len(value) > self.max_len:
            raise ProtocolError(f"{len(value)} entries exceed the limit of {self.max_len}",
                                field=where)
        out: dict[str, int] = {}
        for key, number in value.items():
            name = self.keys.to_wire(key, f"{where}.<key>")
            out[name] = self.values.to_wire(number, f"{where}[{name!r}]")
        return out

    to_wire = _check
    from_wire = _check

    def describe(self) -> str:
        """One-line wire description."""
        return f"map (<= {self.max_len}) of str -> uint64"


class Struct(Kind):
    """A nested schema dataclass, as a msgpack map keyed by field name."""

    def __init__(self, cls: type[Any]) -> None:
        self.cls = cls

    def to_wire(self, value: Any, where: str) -> dict[str, Any]:
        """The dataclass as a map (fields in declaration order)."""
        if not isinstance(value, self.cls):
            raise ProtocolError(f"must be a {self.cls.__name__}, got {type_name(value)}",
                                field=where)
        return struct_to_wire(value, where)

    def from_wire(self, raw: Any, where: str) -> Any:
        """The dataclass built from a map (unknown keys ignored)."""
        return struct_from_wire(self.cls, raw, where)

    def describe(self) -> str:
        """One-line wire description."""
        return f"map {self.cls.__name__}"


@dataclasses.dataclass(frozen=True)
class FieldSpec:
    """One schema field: name, kind, and default (``dataclasses.MISSING`` if required)."""

    name: str
    kind: Kind
    default: Any
    default_factory: Any

    @property
    def required(self) -> bool:
        """Whether a received message must carry this field."""
        return self.default is dataclasses.MISSING and \
            self.default_factory is dataclasses.MISSING

    def default_value(self) -> Any:
        """A fresh default value."""
        if self.default_factory is not dataclasses.MISSING:
            return self.default_factory()
        return self.default


SCHEMA_ATTR = "__wire_fields__"


def wire(kind: Kind, *, default: Any = dataclasses.MISSING,
         default_factory: Callable[[], Any] | Any = dataclasses.MISSING) -> Any:
    """Declare a dataclass field with its wire kind."""
    if default_factory is not dataclasses.MISSING:
        return dataclasses.field(default_factory=default_factory, metadata={"kind": kind})
    return dataclasses.field(default=default, metadata={"kind": kind})


def schema_of(cls: type[Any]) -> tuple[FieldSpec, ...]:
    """The wire fields of a schema dataclass (cached on the class)."""
    cached = cls.__dict__.get(SCHEMA_ATTR)
    if cached is None:
        cached = tuple(FieldSpec(f.name, f.metadata["kind"], f.default, f.default_factory)
                       for f in dataclasses.fields(cls) if "kind" in f.metadata)
        setattr(cls, SCHEMA_ATTR, cached)
    return cached  # type: ignore[no-any-return]


_CODERS_ATTR = "__wire_coders__"
_ABSENT = object()


def _coders(cls: type[Any]) -> tuple[tuple[str, str, Any, Any, FieldSpec], ...]:
    """Per field: (name, ".name", to_wire, from_wire, spec), cached on the class."""
    cached = cls.__dict__.get(_CODERS_ATTR)
    if cached is None:
        cached = tuple((spec.name, "." + spec.name, spec.kind.to_wire, spec.kind.from_wire, spec)
                       for spec in schema_of(cls))
        setattr(cls, _CODERS_ATTR, cached)
    return cached  # type: ignore[no-any-return]


def struct_to_wire(value: Any, where: str) -> dict[str, Any]:
    """Validate a schema dataclass (fields, then its ``validate``) and return its map."""
    out = {name: to_wire(getattr(value, name), where + suffix)
           for name, suffix, to_wire, _, _ in _coders(type(value))}
    value.validate(where)
    return out


def struct_from_wire(cls: type[Any], raw: Any, where: str) -> Any:
    """Build a schema dataclass from a received map; unknown keys are ignored."""
    if type(raw) is not dict:
        raise ProtocolError(f"must be a map, got {type_name(raw)}", field=where)
    values: dict[str, Any] = {}
    get = raw.get
    for name, suffix, _, from_wire, spec in _coders(cls):
        item = get(name, _ABSENT)
        if item is not _ABSENT:
            values[name] = from_wire(item, where + suffix)
        elif spec.required:
            raise ProtocolError("missing", field=where + suffix)
        else:
            values[name] = spec.default_value()
    obj = cls(**values)
    obj.validate(where)
    return obj


__all__ = ["INT64_MAX", "INT64_MIN", "MAX_STR_LEN", "SCHEMA_ATTR", "UINT32_MAX", "UINT64_MAX",
           "WIRE_DTYPES", "Array", "Bool", "Choice", "Counters", "FieldSpec", "Float", "Int",
           "Kind", "ListOf", "Nullable", "Str", "Struct", "is_key_chunk", "schema_of",
           "struct_from_wire", "struct_to_wire", "wire"]
