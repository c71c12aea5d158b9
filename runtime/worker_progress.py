"""When each loop of a daemon last made progress: a hung worker told from a busy one.

The daemon's watchdog (:class:`runtime.service.Service`) feeds systemd only
while every watched loop made progress; this is its record.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager


class WorkerProgress:
    """When each loop of a daemon last made progress, to tell a hung one from a busy one.

    Every watched loop calls :meth:`beat` once per iteration. A loop that is
    about to run one long operation with a known bound (a plan) declares it
    with :meth:`busy`: until that budget runs out it is not stalled, past it
    it is. Thread-safe: loops beat from their own threads, the watchdog reads.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._last: dict[str, float] = {}  # [s] monotonic time of the last beat
        self._busy_until: dict[str, float] = {}  # [s] monotonic end of a declared operation
        # operations bounded by their thread's CPU time: name -> its CPU clock
        self._busy_cpu: dict[str, _ThreadCpu] = {}

    def watch(self, name: str, now: float | None = None) -> None:
        """Start watching loop ``name`` (counts as having just made progress)."""
        self.beat(name, now)

    def unwatch(self, name: str) -> None:
        """Stop watching loop ``name`` (it ended on purpose)."""
        with self._lock:
            self._last.pop(name, None)
            self._busy_until.pop(name, None)

    def beat(self, name: str, now: float | None = None) -> None:
        """Loop ``name`` made progress."""
        with self._lock:
            self._last[name] = time.monotonic() if now is None else now

    @contextmanager
    def busy(self, name: str, budget_s: float, cpu: bool = False) -> Iterator[None]:
        """Loop ``name`` runs one operation that may take up to ``budget_s`` [s] without beats.

        ``cpu``: the budget is the calling thread's CPU time (an operation whose own
        cap counts that, as the planner's does: on a loaded host its wall time is a
        multiple of it). Past ``budget_s`` of wall time such an operation is not
        stalled while its thread keeps using CPU; it is once the thread stops
        running (hung: blocked, no progress) or has used its whole CPU budget.
        """
        with self._lock:
            self._busy_until[name] = time.monotonic() + budget_s
            if cpu:
                self._busy_cpu[name] = _ThreadCpu(budget_s)
        try:
            yield
        finally:
            with self._lock:
                self._busy_until.pop(name, None)
                self._busy_cpu.pop(name, None)
                if name in self._last:
                    self._last[name] = time.monotonic()

    def stalled(self, limit_s: float, now: float | None = None) -> dict[str, float]:
        """Loops silent for more than ``limit_s`` [s] outside a declared operation: name -> [s]."""
        now = time.monotonic() if now is None else now
        with self._lock:
            out = {}
            for name, last in self._last.items():
                if now - last <= limit_s or now <= self._busy_until.get(name, -math.inf):
                    continue
                thread_cpu = self._busy_cpu.get(name)
                if thread_cpu is not None and thread_cpu.running(now, limit_s):
                    continue
                out[name] = now - last
            return out


    @property
    def names(self) -> list[str]:
        """The loops watched."""
        with self._lock:
            return sorted(self._last)


MIN_PROGRESS_CPU_S = 0.005  # [s] CPU that counts as running: a blocked thread's clock still
#   creeps by microseconds (9 us over 1 s of time.sleep measured here)


class _ThreadCpu:
    """The CPU clock of the thread that declared an operation, and when it last advanced."""

    def __init__(self, budget_s: float) -> None:
        self.clock = time.pthread_getcpuclockid(threading.get_ident())
        self.budget_s = budget_s  # [s] of this thread's CPU time
        self.start = self.seen = time.clock_gettime(self.clock)  # [s] CPU time
        self.advanced_at = time.monotonic()

    def running(self, now: float, limit_s: float) -> bool:
        """Whether the thread used CPU within the last ``limit_s`` [s] and has budget left."""
        try:
            used = time.clock_gettime(self.clock)
        except OSError:  # the thread is gone
            return False
        if used - self.seen >= MIN_PROGRESS_CPU_S:
            self.seen, self.advanced_at = used, now
        return used - self.start <= self.budget_s and now - self.advanced_at <= limit_s


__all__ = ["MIN_PROGRESS_CPU_S", "WorkerProgress"]
