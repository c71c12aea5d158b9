"""Field kinds of the wire schema: how one message field is checked and (de)serialised.

Every message field declares one kind (see ``protocol.messages``). A kind turns a
Python value into its msgpack form (``to_wire``) and back (``from_wire``), checking
type, range, shape, dtype and size on both ways. Every failure is a
:class:`~protocol.errors.ProtocolError` whose ``field`` is the dotted path of the
offending value (``FootstepPlan.footsteps[3].swing``), so that a receiver can log
one line that names the problem.

Numeric arrays travel as ``[dtype, shape, data]``: ``dtype`` one of
:data:`WIRE_DTYPES` (little-endian), ``shape`` a list of non-negative ints,
``data`` a msgpack ``bin`` of exactly ``prod(shape) * itemsize`` bytes in C order.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from protocol.checks import finite_number, in_range, type_name
from protocol.errors import ProtocolError

# Wire name -> numpy dtype (always little-endian on the wire).
WIRE_DTYPES: dict[str, np.dtype[Any]] = {
    "uint8": np.dtype("<u1"),
    "uint16": np.dtype("<u2"),
    "int32": np.dtype("<i4"),
    "int64": np.dtype("<i8"),
    "float32": np.dtype("<f4"),
    "float64": np.dtype("<f8"),
}

INT64_MIN = -(2**63)
INT64_MAX = 2**63 - 1
UINT64_MAX = 2**64 - 1
UINT32_MAX = 2**32 - 1

MAX_STR_LEN = 256  # [characters] default cap of a string field


class Kind:
    """How one field is validated and converted (base class)."""

    def to_wire(self, value: Any, where: str, /) -> Any:
        """Validate a Python value and return its msgpack form."""
        raise NotImplementedError

    def from_wire(self, raw: Any, where: str, /) -> Any:
        """Validate a msgpack value and return its Python form."""
        raise NotImplementedError

    def describe(self) -> str:
        """One-line wire description for SPEC.md."""
        raise NotImplementedError


class Float(Kind):
    """A finite float64 scalar with optional bounds (ints on the wire are accepted)."""

    def __init__(self, *, ge: float | None = None, gt: float | None = None,
                 le: float | None = None, lt: float | None = None) -> None:
        self.ge, self.gt, self.le, self.lt = ge, gt, le, lt
        self.bounded = any(bound is not None for bound in (ge, gt, le, lt))

    def _check(self, value: Any, where: str) -> float:
        if type(value) is float and math.isfinite(value):  # the common case, inline
            number = value
        else:
            number = finite_number(value, where, error=ProtocolError)
        if self.bounded:
            in_range(number, where, gt=self.gt, ge=self.ge, lt=self.lt, le=self.le,
                     error=ProtocolError)
        return number

    to_wire = _check
    from_wire = _check

    def describe(self) -> str:
        """One-line wire description."""
        bounds = [f"{op} {v}" for op, v in ((">=", self.ge), (">", self.gt),
                                            ("<=", self.le), ("<", self.lt)) if v is not None]
        return "float64" + (f" ({', '.join(bounds)})" if bounds else "")


class Int(Kind):
    """An integer scalar within [ge, le] (bools refused)."""

    def __init__(self, *, ge: int = INT64_MIN, le: int = INT64_MAX) -> None:
        self.ge, self.le = ge, le

    def _check(self, value: Any, where: str) -> int:
        if type(value) is int:
            if self.ge <= value <= self.le:
                return value
        elif isinstance(value, bool) or not isinstance(value, int | np.integer):
            raise ProtocolError(f"must be an integer, got {type_name(value)}", field=where)
        number = int(value)
        if not self.ge <= number <= self.le:
            raise ProtocolError(f"must be in [{self.ge}, {self.le}], got {number}", field=where)
        return number

    to_wire = _check
    from_wire = _check

    def describe(self) -> str:
        """One-line wire description."""
        return f"int in [{self.ge}, {self.le}]"


class Bool(Kind):
    """A msgpack boolean (ints refused)."""

    def _check(self, value: Any, where: str) -> bool:
        if not isinstance(value, bool | np.bool_):
            raise ProtocolError(f"must be a boolean, got {type_name(value)}", field=where)
        return bool(value)

    to_wire = _check
    from_wire = _check

    def describe(self) -> str:
        """One-line wire description."""
        return "bool"


class Str(Kind):
    """A UTF-8 string of at most ``max_len`` code points, optionally non-empty or a key chunk.

    Lengths count Unicode code points (Python's ``len``): not bytes, not UTF-16
    units, not grapheme clusters ("é" written as one code point is 1, as "e" plus
    a combining accent 2).
    """

    def __init__(self, *, max_len: int = MAX_STR_LEN, non_empty: bool = False,
                 key_chunk: bool = False) -> None:
        self.max_len, self.non_empty, self.key_chunk = max_len, non_empty, key_chunk

    def _check(self, value: Any, where: str) -> str:
        if not isinstance(value, str):
            raise ProtocolError(f"must be a string, got {type_name(value)}", field=where)
        if len(value) > self.max_len:
            raise ProtocolError(f"longer than {self.max_len} code points ({len(value)})",
                                field=where)
        if self.non_empty and not value:
            raise ProtocolError("must not be empty", field=where)
        if self.key_chunk and value and not is_key_chunk(value):
            raise ProtocolError(f"must match [A-Za-z0-9_.-]+, got {value!r}", field=where)
        return value

    to_wire = _check
    from_wire = _check

    def describe(self) -> str:
        """One-line wire description."""
        extra = ", non-empty" if self.non_empty else ""
        extra += ", [A-Za-z0-9_.-]" if self.key_chunk else ""
        return f"str (<= {self.max_len} code points{extra})"


_KEY_CHARS = frozenset("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_.-")


def is_key_chunk(text: str) -> bool:
    """Whether ``text`` may stand as one chunk of a Zenoh key expression."""
    return bool(text) and all(c in _KEY_CHARS for c in text)


class Choice(Kind):
    """A string enum: the member's value on the wire."""

    def __init__(self, cls: type[enum.Enum]) -> None:
        self.cls = cls
        self.by_value = {member.value: member for member in cls}

    def to_wire(self, value: Any, where: str) -> str:
        """Accept a member or its string value."""
        if isinstance(value, self.cls):
            return str(value.value)
        if isinstance(value, str) and value in self.by_value:
            return value
        return self._refuse(value, where)

    def from_wire(self, raw: Any, where: str) -> enum.Enum:
        """Return the member named by ``raw``."""
        if isinstance(raw, str):
            member = self.by_value.get(raw)
            if member is not None:
                return member
        return self._refuse(raw, where)

    def _refuse(self, value: Any, where: str) -> Any:
        shown = repr(value)[:40] if isinstance(value, str) else type_name(value)
        raise ProtocolError(f"must be one of {sorted(self.by_value)}, got {shown}", field=where)

    def describe(self) -> str:
        """One-line wire description."""
        return "str, one of " + " | ".join(f'"{v}"' for v in self.by_value)


class Array(Kind):
    """A numeric array as ``[dtype, shape, bin]``; a name (str) in ``shape`` is a free dimension.

    Attributes:
        dtype: Wire dtype name (a key of :data:`WIRE_DTYPES`).
        shape: Expected shape: an int is a fixed length, a name ("N", "H", ...) any length.
        max_size: Cap on the number of elements.
        nan_ok: Float arrays: NaN allowed (never infinity). Otherwise all finite.
    """

    def __init__(self, dtype: str, shape: tuple[int | str, ...], *, max_size: int,
                 nan_ok: bool = False) -> None:
        self.dtype_name = dtype
        self.dtype = WIRE_DTYPES[dtype]
        self.shape = shape
        self.max_size = max_size
        self.nan_ok = nan_ok
        self.is_float = self.dtype.kind == "f"
        self.ndim = len(shape)
        self.fixed = tuple((axis, n) for axis, n in enumerate(shape) if isinstance(n, int))

    def _check_shape(self, shape: tuple[int, ...], where: str) -> None:
        if len(shape) != self.ndim:
            raise ProtocolError(f"must have {self.ndim} dimensions, got shape {shape}",
                                field=where)
        for axis, want in self.fixed:
            if shape[axis] != want:
                raise ProtocolError(f"must have shape {self._shape_text()}, got {shape}",
                                    field=where)
        size = math.prod(shape)
        if size > self.max_size:
            raise ProtocolError(f"{size} elements exceed the limit of {self.max_size}",
                                field=where)

    def _check_values(self, array: np.ndarray, where: str) -> None:
        if not self.is_float or array.size == 0:
            return
        if self.nan_ok:
            if np.isinf(array).any():
                raise ProtocolError("contains infinity (NaN is the unknown value)", field=where)
        elif not _all_finite(array):
            raise ProtocolError("contains NaN or infinity", field=where)

    def to_wire(self, value: Any, where: str) -> list[Any]:
        """Return ``[dtype, shape, memoryview]`` (no copy for a C-contiguous array)."""
        if type(value) is np.ndarray or isinstance(value, np.ndarray):
            array = value
        else:
            try:
                array = np.asarray(value)
            except (ValueError, TypeError, OverflowError) as exc:
                raise ProtocolError(f"not an array ({exc})", field=where) from None
        if array.dtype != self.dtype:
            if array.dtype.kind not in "biuf" or (array.dtype.kind == "f" and not self.is_float):
                raise ProtocolError(f"must be {self.dtype_name}, got {array.dtype}", field=where)
            if array.dtype.kind in "iu" and array.size and not self.is_float:
                info = np.iinfo(self.dtype)
                if array.min() < info.min or array.max() > info.max:
                    raise ProtocolError(f"values out of {self.dtype_name} range", field=where)
            with np.errstate(over="ignore", invalid="ignore"):  # overflow -> inf, refused below
                array = array.astype(self.dtype)
        self._check_shape(array.shape, where)
        self._check_values(array, where)
        if not array.flags.c_contiguous:
            array = np.ascontiguousarray(array)
        return [self.dtype_name, list(array.shape), array.data.cast("B") if array.size else b""]

    def from_wire(self, raw: Any, where: str) -> np.ndarray:
        """Return a read-only array viewing the received bytes (no copy)."""
        if not isinstance(raw, list) or len(raw) != 3:
            raise ProtocolError("must be an array triple [dtype, shape, data]", field=where)
        dtype_name, shape_raw, data = raw
        if dtype_name != self.dtype_name:
            shown = repr(dtype_name)[:40] if isinstance(dtype_name, str) else type_name(dtype_name)
            raise ProtocolError(f"dtype must be {self.dtype_name!r}, got {shown}", field=where)
        if type(shape_raw) is not list:
            raise ProtocolError("shape must be a list of non-negative integers", field=where)
        for n in shape_raw:
            if type(n) is not int or not 0 <= n <= INT64_MAX:  # type(True) is bool, not int
                raise ProtocolError("shape must be a list of non-negative integers", field=where)
        shape = tuple(shape_raw)
        self._check_shape(shape, where)
        if not isinstance(data, bytes):
            raise ProtocolError(f"data must be bin, got {type_name(data)}", field=where)
        expected = math.prod(shape) * self.dtype.itemsize
        if len(data) != expected:
            raise ProtocolError(f"data has {len(data)} bytes, shape {shape} needs {expected}",
                                field=where)
        array = np.frombuffer(data, dtype=self.dtype).reshape(shape)
        self._check_values(array, where)
        return array

    def _shape_text(self) -> str:
        return "[" + ", ".join(str(n) for n in self.shape) + "]"

    def describe(self) -> str:
        """One-line wire description."""
        notes = [] if all(isinstance(n, int) for n in self.shape) else \
            [f"<= {self.max_size} elements"]
        notes += ["NaN allowed"] if self.nan_ok else (["finite"] if self.is_float else [])
        extra = f" ({', '.join(notes)})" if notes else ""
        return f"array {self.dtype_name} {self._shape_text()}{extra}"


def _all_finite(array: np.ndarray) -> bool:
    """Whether a float array holds no NaN and no infinity.

    A finite sum proves every element finite (NaN and infinity propagate); only
    when the sum is not finite (which large finite values can also cause) do we
    pay for the element-wise test. Small arrays are summed in Python, which is
    quicker than a numpy reduction at that size.
    """
    if array.size <= 32:
        total = sum(array.ravel().tolist())
    else:
        total = float(np.add.reduce(array, axis=None))
    if math.isfinite(total):
        return True
    return bool(np.isfinite(array).all())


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
