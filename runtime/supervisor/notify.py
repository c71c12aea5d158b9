"""The supervisor's end of sd_notify: one datagram socket, each message with its sender's pid.

As systemd's ``/run/systemd/notify``, one socket serves every unit: the kernel
attaches the sending process' credentials (``SO_PASSCRED``), so a message is
matched to the unit whose main process sent it (``NotifyAccess=main``) and a
message from any other process is dropped. The socket is in the abstract
namespace (``NOTIFY_SOCKET=@name``): no file to clean up, no path-length limit.
"""

from __future__ import annotations

import array
import os
import socket
import struct
from dataclasses import dataclass

MAX_DATAGRAM_BYTES = 8192  # systemd's notify messages are at most a few kB
_UCRED = struct.Struct("iII")  # struct ucred: pid, uid, gid


@dataclass(frozen=True)
class Notification:
    """One sd_notify datagram: who sent it and its ``KEY=VALUE`` fields (last one wins)."""

    pid: int | None
    fields: dict[str, str]


def parse_fields(payload: bytes) -> dict[str, str]:
    """The ``KEY=VALUE`` lines of a datagram; lines without ``=`` are ignored (as systemd does)."""
    fields: dict[str, str] = {}
    for line in payload.decode("utf-8", errors="replace").split("\n"):
        key, sep, value = line.partition("=")
        if sep and key:
            fields[key] = value
    return fields


class NotifySocket:
    """A bound, non-blocking notify socket; :meth:`receive` drains it."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.socket = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.socket.setsockopt(socket.SOL_SOCKET, socket.SO_PASSCRED, 1)
        self.socket.bind("\0" + name)
        self.socket.setblocking(False)

    @property
    def address(self) -> str:
        """The ``NOTIFY_SOCKET`` value children get."""
        return "@" + self.name

    def fileno(self) -> int:
        """For select()."""
        return self.socket.fileno()

    def receive(self) -> list[Notification]:
        """Every datagram waiting now."""
        out: list[Notification] = []
        space = socket.CMSG_SPACE(_UCRED.size) + socket.CMSG_SPACE(16 * 4)
        while True:
            try:
                data, ancillary, _flags, _address = self.socket.recvmsg(MAX_DATAGRAM_BYTES, space)
            except (BlockingIOError, InterruptedError):
                return out
            pid: int | None = None
            for level, kind, cdata in ancillary:
                if level != socket.SOL_SOCKET:
                    continue
                if kind == socket.SCM_CREDENTIALS and len(cdata) >= _UCRED.size:
                    pid = _UCRED.unpack_from(cdata)[0]
                elif kind == socket.SCM_RIGHTS:
                    # File descriptors for the fd store: not kept here, never leaked.
                    fds = array.array("i")
                    fds.frombytes(cdata[:len(cdata) - len(cdata) % fds.itemsize])
                    for fd in fds:
                        os.close(fd)
            out.append(Notification(pid=pid, fields=parse_fields(data)))

    def close(self) -> None:
        """Close the socket."""
        self.socket.close()
