"""The stairs wire protocol, version 1, and the project's file contracts.

The top level exposes ``encode(message) -> bytes``, ``decode(data) -> message``
and ``ProtocolError`` (see SPEC.md).
"""

from protocol.errors import InputError, ProtocolError, VersionError

__all__ = ["InputError", "ProtocolError", "VersionError"]
