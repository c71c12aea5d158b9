"""The supervisor's state directory: lock, pid file, state.json and the logs.

Layout (default ``out/stack/`` in the checkout, or ``$STAIRS_STATE_DIR``)::

    supervisor.lock    held (flock) by the running supervisor: the test of "is it up"
    supervisor.pid     its pid, for ``stairs down``
    supervisor.log     its own log
    state.json         every unit's state, rewritten (atomically) on each change
    logs/NAME.log      each unit's stdout and stderr, and the supervisor's lines about it
                       (the previous ``stairs up``'s in ``NAME.log.1``)

The lock, not the pid, says whether a supervisor runs: the kernel drops it the
moment the process ends, whatever ended it, and a reused pid cannot fake it.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

STATE_DIR_ENV = "STAIRS_STATE_DIR"


@dataclass(frozen=True)
class StateDir:
    """Paths inside one supervisor's state directory."""

    path: Path

    @property
    def lock_file(self) -> Path:
        """Held by the running supervisor."""
        return self.path / "supervisor.lock"

    @property
    def pid_file(self) -> Path:
        """The supervisor's pid."""
        return self.path / "supervisor.pid"

    @property
    def supervisor_log(self) -> Path:
        """The supervisor's own log."""
        return self.path / "supervisor.log"

    @property
    def state_file(self) -> Path:
        """Every unit's state (JSON)."""
        return self.path / "state.json"

    @property
    def log_dir(self) -> Path:
        """Per-unit logs."""
        return self.path / "logs"

    def unit_log(self, unit_name: str) -> Path:
        """The log of one unit."""
        return self.log_dir / f"{unit_name}.log"


def default_state_dir(root: Path) -> StateDir:
    """``$STAIRS_STATE_DIR``, else ``out/stack`` in the checkout."""
    env = os.environ.get(STATE_DIR_ENV, "")
    return StateDir(Path(env) if env else root / "out" / "stack")


def supervisor_running(state: StateDir) -> bool:
    """Whether a supervisor holds the state directory's lock right now."""
    try:
        fd = os.open(state.lock_file, os.O_RDONLY)
    except FileNotFoundError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)  # closing drops a lock this probe may have taken
    return False


@contextlib.contextmanager
def hold_lock(state: StateDir, wait_s: float = 1.0) -> Iterator[bool]:
    """Take the supervisor lock for the block; yields False when another supervisor has it.

    Waits up to ``wait_s`` [s] because a ``stairs ps`` probing the lock holds it
    for microseconds; a running supervisor holds it for good.
    """
    state.path.mkdir(parents=True, exist_ok=True)
    fd = os.open(state.lock_file, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        deadline = time.monotonic() + wait_s
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() > deadline:
                    yield False
                    return
                time.sleep(0.02)
        yield True
    finally:
        os.close(fd)


def read_pid(state: StateDir) -> int | None:
    """The supervisor's pid from its pid file (None when absent or unreadable)."""
    try:
        text = state.pid_file.read_text().strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None


def write_json_atomic(path: Path, data: Any) -> None:
    """Write JSON so that a reader sees the old or the new file, never half of one."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True))
    os.replace(tmp, path)


def read_state(state: StateDir) -> dict[str, Any] | None:
    """The last state.json written (None when there is none or it is unreadable)."""
    try:
        data = json.loads(state.state_file.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None
