"""One unit as the supervisor runs it: systemd's state, the process and the deadlines."""

from __future__ import annotations

import subprocess
import time
from dataclasses import dataclass, field
from typing import IO, Any

from runtime.supervisor.restart import Result, StartLimit
from runtime.supervisor.units import ServiceUnit


@dataclass
class UnitRun:
    """One unit as supervised: its state, its process and its deadlines (monotonic [s])."""

    unit: ServiceUnit
    log: IO[bytes]
    start_limit: StartLimit
    active: str = "inactive"  # systemd's ActiveState
    sub: str = "dead"  # systemd's SubState
    proc: subprocess.Popen[bytes] | None = None
    pid: int | None = None  # main process
    pgid: int | None = None  # its process group (the unit's processes)
    since_wall: float = field(default_factory=time.time)  # [s, epoch] of the last change
    started_at: float = 0.0
    start_deadline: float | None = None
    watchdog_deadline: float | None = None
    kill_deadline: float | None = None
    restart_at: float | None = None
    watchdog_s: float = 0.0  # [s] may be changed by WATCHDOG_USEC=
    result: Result | None = None  # of the run in progress or last ended
    last_exit: str = ""
    ready_s: float | None = None  # [s] spawn to READY=1 of the last start
    starts: int = 0
    restarts: int = 0  # NRestarts
    status: str = ""  # last STATUS=
    stop_requested: bool = False
    start_done: bool = False  # the first start job finished (active or failed)
    invocation_id: str = ""  # $INVOCATION_ID of the run: marks its processes

    def set_state(self, active: str, sub: str) -> None:
        """Change state and remember when."""
        if (active, sub) != (self.active, self.sub):
            self.active, self.sub = active, sub
            self.since_wall = time.time()

    @property
    def has_process(self) -> bool:
        """Whether the unit still has a main process or is waiting for its group to go."""
        return self.proc is not None or self.sub.startswith("stop")

    def snapshot(self) -> dict[str, Any]:
        """The unit as state.json shows it."""
        return {
            "name": self.unit.name, "short_name": self.unit.short_name,
            "description": self.unit.description, "active": self.active, "sub": self.sub,
            "pid": self.pid, "pgid": self.pgid, "since": self.since_wall, "ready_s": self.ready_s,
            "starts": self.starts, "restarts": self.restarts,
            "result": self.result.value if self.result is not None else None,
            "last_exit": self.last_exit, "status": self.status,
            "watchdog_s": self.watchdog_s, "restart": self.unit.restart,
            "stop_timeout_s": self.unit.stop_timeout_s, "invocation_id": self.invocation_id,
            "sources": list(self.unit.sources),
        }
