"""Versioned msgpack codec of the stairs bus (SPEC.md, "Wire format").

Every message travels as one msgpack map, the envelope::

    {"version": [1, 0], "type": "DepthFrame", "seq": 17,
     "stamp_ns": 1765530000000000000, "sender": "sim", "body": {...}}

``encode`` validates the message and packs it (numpy arrays go out as msgpack
``bin`` straight from their memory: the only copy is into the output bytes).
``decode`` unpacks and validates everything; whatever the input, the only
exception it raises is :class:`~protocol.errors.ProtocolError` (``VersionError``
for another major version).

The C extension of msgpack is required: importing this module fails loudly if
msgpack fell back to its pure-Python implementation (which is about 10x slower
on the depth frames and joint commands this bus carries).
"""

from __future__ import annotations

import itertools
import os
import struct
import threading
import time
from dataclasses import dataclass
from typing import Any

import msgpack

from protocol.errors import ProtocolError, VersionError
from protocol.fields import UINT32_MAX, UINT64_MAX, Int, Str, struct_from_wire, struct_to_wire
from protocol.messages import MAX_ID_LEN, MESSAGE_TYPES, Message

if getattr(msgpack.Packer, "__module__", "") != "msgpack._cmsgpack":  # pragma: no cover
    raise ImportError(
        "protocol: msgpack's C extension is not loaded (pure-Python fallback "
        f"{msgpack.Packer.__module__!r} in use; is MSGPACK_PUREPYTHON set, or was msgpack "
        "installed without its compiled wheel?). Reinstall msgpack from a binary wheel.")

from msgpack import _cmsgpack

PROTOCOL_MAJOR = 1
PROTOCOL_MINOR = 0
PROTOCOL_VERSION = f"{PROTOCOL_MAJOR}.{PROTOCOL_MINOR}"

MAX_MESSAGE_BYTES = 96 * 1024 * 1024  # [bytes] cap on one encoded message
MAX_STR_BYTES = 64 * 1024  # [bytes] cap on any one msgpack string
MAX_CONTAINER_LEN = 1 << 20  # [items] cap on any one msgpack array or map
MAX_NESTING = 32  # [levels] containers inside containers; the envelope map is level 1
LARGE_ARRAY_BYTES = 16 * 1024  # [bytes] arrays from this size are copied once, not twice

_SEQ = Int(ge=0, le=UINT64_MAX)
_STAMP = Int(ge=0, le=2**63 - 1)
_SENDER = Str(max_len=MAX_ID_LEN, non_empty=True)
_MINOR = Int(ge=0, le=UINT32_MAX)

DEFAULT_SENDER = f"pid{os.getpid()}"  # used when encode() is given no sender
_sequence = itertools.count()
_local = threading.local()


@dataclass(frozen=True)
class Envelope:
    """The header every message carries.

    Attributes:
        major: Protocol major version (1).
        minor: Protocol minor version of the sender.
        type: Message type name (``Message.TYPE``).
        seq: Sender's sequence number (per sender, increasing).
        stamp_ns: Send time [ns] since the Unix epoch (``time.time_ns()``).
        sender: Sender id.
    """

    major: int
    minor: int
    type: str
    seq: int
    stamp_ns: int
    sender: str

    @property
    def version(self) -> str:
        """``"major.minor"``."""
        return f"{self.major}.{self.minor}"


def _packer() -> Any:
    packer = getattr(_local, "packer", None)
    if packer is None:
        packer = _cmsgpack.Packer(use_bin_type=True, use_single_float=False, autoreset=True)
        _local.packer = packer
    return packer


def _map_header(n: int) -> bytes:
    if n < 16:
        return bytes((0x80 | n,))
    if n < 0x10000:
        return b"\xde" + struct.pack(">H", n)
    return b"\xdf" + struct.pack(">I", n)


def _bin_header(n: int) -> bytes:
    if n < 0x100:
        return b"\xc4" + bytes((n,))
    if n < 0x10000:
        return b"\xc5" + struct.pack(">H", n)
    return b"\xc6" + struct.pack(">I", n)


def _is_large_array(value: Any) -> bool:
    return (type(value) is list and len(value) == 3 and type(value[2]) is memoryview
            and value[2].nbytes >= LARGE_ARRAY_BYTES)


def _pack_envelope(envelope: dict[str, Any]) -> bytes:
    """Return the envelope as msgpack bytes, copying each large array's data exactly once.

    ``Packer.pack`` copies twice (into its buffer, then into the returned
    bytes). For bodies with large arrays (depth images, maps) the map is written
    piece by piece instead and joined once, the array data going straight from
    its memory into the output. The bytes are identical to ``Packer.pack``'s.
    """
    body: dict[str, Any] = envelope["body"]
    pack = _packer().pack
    if not any(_is_large_array(value) for value in body.values()):
        data: bytes = pack(envelope)
        return data
    chunks: list[Any] = [_map_header(len(envelope))]
    for key, value in envelope.items():
        if key != "body":
            chunks.append(pack(key))
            chunks.append(pack(value))
    chunks.append(pack("body"))
    chunks.append(_map_header(len(body)))
    for key, value in body.items():
        chunks.append(pack(key))
        if _is_large_array(value):
            dtype_name, shape, view = value
            chunks.append(b"\x93")
            chunks.append(pack(dtype_name))
            chunks.append(pack(shape))
            chunks.append(_bin_header(view.nbytes))
            chunks.append(view)
        else:
            chunks.append(pack(value))
    return b"".join(chunks)


def encode(message: Message, *, seq: int | None = None, stamp_ns: int | None = None,
           sender: str | None = None) -> bytes:
    """Validate ``message`` and return its envelope as msgpack bytes.

    Args:
        message: Any message of ``protocol.messages``.
        seq: Sequence number (default: a process-wide counter from 0).
        stamp_ns: Send stamp [ns] (default: ``time.time_ns()``).
        sender: Sender id (default: ``DEFAULT_SENDER``).

    Raises:
        ProtocolError: The message is invalid (NaN, wrong shape, ...), naming the field.
    """
    cls = type(message)
    if MESSAGE_TYPES.get(getattr(cls, "TYPE", "")) is not cls:
        raise ProtocolError(f"not a protocol message: {cls.__name__}", field="type")
    envelope = {
        "version": [PROTOCOL_MAJOR, PROTOCOL_MINOR],
        "type": cls.TYPE,
        "seq": _SEQ.to_wire(next(_sequence) if seq is None else seq, "seq"),
        "stamp_ns": _STAMP.to_wire(time.time_ns() if stamp_ns is None else stamp_ns,
                                   "stamp_ns"),
        "sender": _SENDER.to_wire(DEFAULT_SENDER if sender is None else sender, "sender"),
        "body": struct_to_wire(message, cls.TYPE),
    }
    try:
        data = _pack_envelope(envelope)
    except (OverflowError, ValueError, TypeError) as exc:  # pragma: no cover (validated)
        raise ProtocolError(f"cannot pack ({exc})", field=cls.TYPE) from None
    if len(data) > MAX_MESSAGE_BYTES:
        raise ProtocolError(f"{len(data)} bytes exceed the limit of {MAX_MESSAGE_BYTES}",
                            field=cls.TYPE)
    return data


def validate(message: Message) -> None:
    """Check ``message`` as ``encode`` would, without encoding it (ProtocolError if invalid)."""
    cls = type(message)
    if MESSAGE_TYPES.get(getattr(cls, "TYPE", "")) is not cls:
        raise ProtocolError(f"not a protocol message: {cls.__name__}", field="type")
    struct_to_wire(message, cls.TYPE)


def decode(data: Any) -> Message:
    """Decode and validate one message; raises only ProtocolError."""
    return decode_envelope(data)[1]


def decode_envelope(data: Any) -> tuple[Envelope, Message]:
    """Decode and validate one message with its envelope; raises only ProtocolError.

    Args:
        data: The received bytes (``bytes``, ``bytearray``, ``memoryview``, or an
            object with ``to_bytes()`` such as a Zenoh payload).
    """
    try:
        return _decode(data)
    except ProtocolError:
        raise
    except Exception as exc:  # a validator missed a case: still only ProtocolError out
        error = ProtocolError(f"malformed message ({type(exc).__name__}: {exc})"[:300],
                              field="payload")
        error.internal = True  # type: ignore[attr-defined]  # the fuzz test looks for these
        raise error from None


def _unpack(data: Any) -> Any:
    if not isinstance(data, bytes | bytearray | memoryview):
        to_bytes = getattr(data, "to_bytes", None)
        if to_bytes is None or isinstance(data, int):
            raise ProtocolError(f"expected bytes, got {type(data).__name__}", field="payload")
        data = to_bytes()
        if not isinstance(data, bytes | bytearray | memoryview):
            raise ProtocolError(f"expected bytes, got {type(data).__name__}", field="payload")
    size = memoryview(data).nbytes
    if size > MAX_MESSAGE_BYTES:
        raise ProtocolError(f"{size} bytes exceed the limit of {MAX_MESSAGE_BYTES}",
                            field="payload")
    if size == 0:
        raise ProtocolError("empty message", field="payload")
    try:
        raw = _cmsgpack.unpackb(
            data, raw=False, use_list=True, strict_map_key=True,
            object_pairs_hook=_map_of_pairs,
            max_str_len=min(size, MAX_STR_BYTES), max_bin_len=size,
            max_array_len=min(size, MAX_CONTAINER_LEN), max_map_len=min(size, MAX_CONTAINER_LEN),
            max_ext_len=0)
    except ProtocolError:  # from _map_of_pairs
        raise
    except RecursionError:
        raise ProtocolError("nested too deeply", field="payload") from None
    except MemoryError:
        raise ProtocolError("too large to unpack", field="payload") from None
    except Exception as exc:  # msgpack's FormatError, ExtraData, StackError, ValueError, ...
        text = f"not valid msgpack ({type(exc).__name__}: {exc})"[:200]
        raise ProtocolError(text, field="payload") from None
    _check_nesting(raw)
    return raw


def _map_of_pairs(pairs: list[tuple[Any, Any]]) -> dict[str, Any]:
    """A msgpack map as a dict: keys are str (not bin) and none appears twice."""
    out = dict(pairs)
    if len(out) != len(pairs):
        seen: set[Any] = set()
        for key, _ in pairs:
            if key in seen:
                raise ProtocolError(f"map key {str(key)[:40]!r} appears twice", field="payload")
            seen.add(key)
    for key in out:
        if type(key) is not str:
            raise ProtocolError(f"map keys must be str, got {type(key).__name__}",
                                field="payload")
    return out


def _check_nesting(raw: Any) -> None:
    """Refuse containers nested deeper than MAX_NESTING (the root is level 1).

    The C unpacker itself stops at 1024 levels; the limit here is the contract's
    (SPEC 4), low enough for any decoder to recurse safely.
    """
    stack = [(raw, 1)] if type(raw) in (dict, list) else []
    while stack:
        node, level = stack.pop()
        if level > MAX_NESTING:
            raise ProtocolError(f"containers nested deeper than {MAX_NESTING} levels",
                                field="payload")
        for child in (node.values() if type(node) is dict else node):
            if type(child) in (dict, list):
                stack.append((child, level + 1))


def _decode(data: Any) -> tuple[Envelope, Message]:
    raw = _unpack(data)
    if not isinstance(raw, dict):
        raise ProtocolError(f"must be a map, got {type(raw).__name__}", field="envelope")
    version = raw.get("version")
    if not (isinstance(version, list) and len(version) == 2 and
            all(isinstance(v, int) and not isinstance(v, bool) for v in version)):
        raise ProtocolError("must be [major, minor] integers", field="version")
    major, minor = version
    if major != PROTOCOL_MAJOR:
        raise VersionError(f"major version {major} is not supported (this is "
                           f"{PROTOCOL_VERSION}; a message of another major version is refused)",
                           field="version")
    minor = _MINOR.from_wire(minor, "version")
    type_name = raw.get("type")
    cls = MESSAGE_TYPES.get(type_name) if isinstance(type_name, str) else None
    if cls is None:
        shown = repr(type_name)[:60] if isinstance(type_name, str) else type(type_name).__name__
        raise ProtocolError(f"unknown message type {shown}", field="type")
    for key in ("seq", "stamp_ns", "sender", "body"):
        if key not in raw:
            raise ProtocolError("missing", field=key)
    envelope = Envelope(major=major, minor=minor, type=cls.TYPE,
                        seq=_SEQ.from_wire(raw["seq"], "seq"),
                        stamp_ns=_STAMP.from_wire(raw["stamp_ns"], "stamp_ns"),
                        sender=_SENDER.from_wire(raw["sender"], "sender"))
    message = struct_from_wire(cls, raw["body"], cls.TYPE)
    return envelope, message
