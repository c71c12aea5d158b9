"""The numeric array kind of the wire schema: ``[dtype, shape, data]`` checked both ways.

Numeric arrays travel as ``[dtype, shape, data]``: ``dtype`` one of
:data:`WIRE_DTYPES` (little-endian), ``shape`` a list of non-negative ints,
``data`` a msgpack ``bin`` of exactly ``prod(shape) * itemsize`` bytes in C order.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from protocol.checks import type_name
from protocol.errors import ProtocolError
from protocol.scalar_kinds import INT64_MAX, Kind

# Wire name -> numpy dtype (always little-endian on the wire).
WIRE_DTYPES: dict[str, np.dtype[Any]] = {
    "uint8": np.dtype("<u1"),
    "uint16": np.dtype("<u2"),
    "int32": np.dtype("<i4"),
    "int64": np.dtype("<i8"),
    "float32": np.dtype("<f4"),
    "float64": np.dtype("<f8"),
}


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
