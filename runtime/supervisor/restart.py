"""When systemd restarts a service (pure): how a run ended, ``Restart=``, the start limit.

The table is systemd.service(5)'s "Exit causes and the effect of the Restart=
settings": a clean exit is code 0 (or a ``SuccessExitStatus=``) or one of the
clean signals SIGHUP, SIGINT, SIGTERM, SIGPIPE; so a daemon killed with
SIGKILL, or one that crashes, restarts under ``on-failure``, while one stopped
with SIGTERM does not. A service stopped by the operator never restarts.
"""

from __future__ import annotations

import signal
from collections import deque
from enum import StrEnum

from runtime.supervisor.units import ServiceUnit

# Signals whose default action dumps core (signal(7)): systemd's "core-dump" result.
CORE_SIGNALS = frozenset(int(s) for s in (
    signal.SIGQUIT, signal.SIGILL, signal.SIGTRAP, signal.SIGABRT, signal.SIGBUS, signal.SIGFPE,
    signal.SIGSEGV, signal.SIGSYS, signal.SIGXCPU, signal.SIGXFSZ))


class Result(StrEnum):
    """How a service's run ended (systemd's ``Result=`` property)."""

    SUCCESS = "success"
    EXIT_CODE = "exit-code"  # a non-zero exit code
    SIGNAL = "signal"  # killed by a signal that is not clean
    CORE_DUMP = "core-dump"  # killed by a signal that dumps core
    TIMEOUT = "timeout"  # not READY within TimeoutStartSec (or not stopped in time)
    WATCHDOG = "watchdog"  # WATCHDOG=1 did not come within WatchdogSec
    START_LIMIT_HIT = "start-limit-hit"  # started too often within StartLimitIntervalSec
    RESOURCES = "resources"  # could not be started at all (an EnvironmentFile= missing)
    PROTOCOL = "protocol"  # a Type=notify service that exited 0 before READY=1


def exit_result(unit: ServiceUnit, returncode: int) -> Result:
    """Classify a main process' end from its ``Popen.returncode`` (negative: the signal)."""
    if returncode >= 0:
        if returncode in unit.success_exit_codes or "-" in unit.exec_prefixes:
            return Result.SUCCESS
        return Result.EXIT_CODE
    signum = -returncode
    if signum in unit.success_signals:
        return Result.SUCCESS
    return Result.CORE_DUMP if signum in CORE_SIGNALS else Result.SIGNAL


def needs_restart(policy: str, result: Result) -> bool:
    """Whether ``Restart=policy`` restarts a service whose run ended with ``result``.

    systemd's ``service_shall_restart()``: ``on-failure`` is every result but
    success, ``on-abnormal`` also leaves out a non-zero exit code; a start
    refused by the start limit is never restarted.
    """
    if result == Result.START_LIMIT_HIT:
        return False
    if policy == "always":
        return True
    if policy == "on-success":
        return result == Result.SUCCESS
    if policy == "on-failure":
        return result != Result.SUCCESS
    if policy == "on-abnormal":
        return result not in (Result.SUCCESS, Result.EXIT_CODE)
    if policy == "on-watchdog":
        return result == Result.WATCHDOG
    if policy == "on-abort":
        return result in (Result.SIGNAL, Result.CORE_DUMP)
    return False


def describe_exit(returncode: int) -> str:
    """``status=1`` or ``signal=KILL``, as systemd words it."""
    if returncode >= 0:
        return f"status={returncode}"
    try:
        return f"signal={signal.Signals(-returncode).name.removeprefix('SIG')}"
    except ValueError:
        return f"signal={-returncode}"


class StartLimit:
    """``StartLimitBurst=`` starts allowed within ``StartLimitIntervalSec=`` (0: no limit)."""

    def __init__(self, interval_s: float, burst: int) -> None:
        self.interval_s = interval_s
        self.burst = burst
        self._starts: deque[float] = deque()

    def allow(self, now_s: float) -> bool:
        """Record a start at ``now_s`` [s, monotonic]; False when it exceeds the limit."""
        if self.interval_s <= 0 or self.burst <= 0:
            return True
        while self._starts and now_s - self._starts[0] >= self.interval_s:
            self._starts.popleft()
        if len(self._starts) >= self.burst:
            return False
        self._starts.append(now_s)
        return True
