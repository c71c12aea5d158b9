"""Processes by group, read from /proc: systemd's cgroup, approximated by a process group.

Each unit's main process starts a session of its own, so the unit's processes
(a daemon and, say, its render worker) share one process group, which stands
for the unit's control group: ``KillMode=control-group`` signals the group,
and a unit has stopped when no live (non-zombie) process is left in it.
"""

from __future__ import annotations

import os
import signal


def _stat_fields(pid: int) -> list[str] | None:
    """Fields of /proc/PID/stat after the command name (state first), or None."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as handle:
            text = handle.read().decode(errors="replace")
    except OSError:
        return None
    # The command name is in parentheses and may itself contain spaces and parentheses.
    return text[text.rfind(")") + 2:].split()


def group_members(pgid: int) -> list[int]:
    """Live processes of process group ``pgid`` (zombies, already dead, are left out)."""
    members = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        fields = _stat_fields(int(entry))
        if fields is None or len(fields) < 3:
            continue
        if int(fields[2]) == pgid and fields[0] not in ("Z", "X"):
            members.append(int(entry))
    return members


def is_alive(pid: int) -> bool:
    """Whether ``pid`` exists and is not a zombie."""
    fields = _stat_fields(pid)
    return fields is not None and bool(fields) and fields[0] not in ("Z", "X")


def command_line(pid: int) -> list[str]:
    """The argv of ``pid`` ([] when it is gone)."""
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as handle:
            raw = handle.read()
    except OSError:
        return []
    return [part.decode(errors="replace") for part in raw.split(b"\0") if part]


def signal_group(pgid: int, signum: int) -> None:
    """Send ``signum`` to a process group (gone already: nothing to do)."""
    try:
        os.killpg(pgid, signum)
    except (ProcessLookupError, PermissionError):
        pass


def signal_process(pid: int, signum: int) -> None:
    """Send ``signum`` to one process (gone already: nothing to do)."""
    try:
        os.kill(pid, signum)
    except (ProcessLookupError, PermissionError):
        pass


def signal_name(signum: int) -> str:
    """``SIGTERM`` for 15."""
    try:
        return signal.Signals(signum).name
    except ValueError:
        return str(signum)


def has_variable(pid: int, assignment: str) -> bool:
    """Whether ``NAME=VALUE`` is in the environment ``pid`` started with."""
    try:
        with open(f"/proc/{pid}/environ", "rb") as handle:
            raw = handle.read()
    except OSError:
        return False
    return assignment.encode() in raw.split(b"\0")
