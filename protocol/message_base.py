"""What every message of the stairs bus shares: limits, common field kinds, enums, the record base.

The messages themselves live by concept in ``plan_messages``, ``robot_messages`` and
``sensing_messages``; ``protocol.messages`` gathers them and states their
conventions (units, frames, read-only arrays). :class:`Record` gives every schema
dataclass value equality (arrays by value, NaN equal to NaN) and a cross-field
``validate``; :func:`register` enters a top-level message in ``MESSAGE_TYPES``.
"""

from __future__ import annotations

import enum
import math
from typing import Any, ClassVar, TypeVar

import numpy as np
import numpy.typing as npt

from protocol.errors import ProtocolError
from protocol.fields import (
    UINT64_MAX,
    Array,
    Int,
    ListOf,
    Str,
    schema_of,
)

F64 = npt.NDArray[np.float64]
F32 = npt.NDArray[np.float32]

# Size limits [elements unless stated] (SPEC.md, "Limits").
MAX_ID_LEN = 64  # [code points] plan ids, goal ids, sender ids
MAX_TEXT_LEN = 1024  # [code points] reasons, details
MAX_JOINTS = 64
MAX_FOOTSTEPS = 1024
MAX_SWING_SAMPLES = 1024
MAX_IMAGE_SIDE = 2048  # [px] depth frame width and height
MAX_MAP_CELLS = 4_194_304  # 2048 x 2048 cells, 16 MiB per float32 layer
MAX_TREE_VERTICES = 262_144
MAX_COUNTERS = 128
QUATERNION_NORM_TOLERANCE = 1e-3  # [-] allowed | |q| - 1 |

# The robot's clock: RobotState.tick x this is the robot's time (DESIGN 3: NAO's 100 Hz
# sensor and joint cycle); the one default of every control period in the project.
CONTROL_PERIOD_S = 0.01  # [s]

STAMP_NS = Int(ge=0, le=2**63 - 1)
TICK = Int(ge=0, le=UINT64_MAX)
ID = Str(max_len=MAX_ID_LEN)
TEXT = Str(max_len=MAX_TEXT_LEN)
VEC3 = Array("float64", (3,), max_size=3)
QUAT = Array("float64", (4,), max_size=4)
POSE4 = Array("float64", (4,), max_size=4)
FSR4 = Array("float64", (4,), max_size=4)
JOINT_VECTOR = Array("float64", ("N",), max_size=MAX_JOINTS)
JOINT_NAMES = ListOf(Str(max_len=MAX_ID_LEN, non_empty=True), max_len=MAX_JOINTS)
MAP_LAYER = Array("float32", ("ny", "nx"), max_size=MAX_MAP_CELLS, nan_ok=True)


class Side(enum.StrEnum):
    """Which foot."""

    LEFT = "left"
    RIGHT = "right"


class Support(enum.StrEnum):
    """Support phase of the gait (DESIGN 4.3 ``support``: 0 double, 1 left, 2 right)."""

    DOUBLE = "double"
    LEFT = "left"
    RIGHT = "right"


class ExecutionState(enum.StrEnum):
    """State of the gait daemon with respect to a footstep plan."""

    IDLE = "idle"  # no plan
    EXECUTING = "executing"  # walking the plan
    DONE = "done"  # every footstep executed, standing in double support
    STOPPED = "stopped"  # cancelled; standing
    FAILED = "failed"  # could not go on (e.g. infeasible MPC); see detail
    FALLEN = "fallen"  # the robot fell


def _values_equal(a: Any, b: Any) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        if a is None or b is None:
            return False
        x, y = np.asarray(a), np.asarray(b)
        if x.shape != y.shape:
            return False
        floats = x.dtype.kind == "f" and y.dtype.kind == "f"
        return bool(np.array_equal(x, y, equal_nan=floats))
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return len(a) == len(b) and all(_values_equal(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float) and a != a and b != b:
        return True
    return bool(a == b)


class Record:
    """Base of every schema dataclass: value equality and cross-field validation."""

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        return all(_values_equal(getattr(self, s.name), getattr(other, s.name))
                   for s in schema_of(type(self)))

    __hash__ = None  # type: ignore[assignment]

    def validate(self, where: str) -> None:
        """Check constraints between fields (raise ProtocolError); fields are valid already."""


class Message(Record):
    """Base of the top-level messages: each has a unique wire ``TYPE`` name."""

    TYPE: ClassVar[str]


MESSAGE_TYPES: dict[str, type[Message]] = {}

M = TypeVar("M", bound=type[Message])


def register(cls: M) -> M:
    """Class decorator: a top-level message, registered under its class name."""
    cls.TYPE = cls.__name__
    MESSAGE_TYPES[cls.TYPE] = cls
    schema_of(cls)
    return cls


def check_quaternion(q: np.ndarray, where: str) -> None:
    """A unit quaternion within QUATERNION_NORM_TOLERANCE (ProtocolError naming ``where``)."""
    x, y, z, w = np.asarray(q, dtype=np.float64).tolist()
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        raise ProtocolError(f"quaternion must have unit norm, got |q| = {norm:.6g}", field=where)


def check_same_length(where: str, **arrays: Any) -> None:
    """Every present value as long as the first; the error names the first one that is not."""
    items = [(name, len(value)) for name, value in arrays.items() if value is not None]
    reference, length = items[0]
    for name, n in items[1:]:
        if n != length:
            raise ProtocolError(f"has {n} entries, {reference} has {length}",
                                field=f"{where}.{name}")
