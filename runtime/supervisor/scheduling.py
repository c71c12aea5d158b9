"""A unit's CPU and I/O scheduling (``Nice=``, ``CPUWeight=``, ...) applied to its process.

systemd applies these in the service's process before it executes the
command (systemd.exec(5), systemd.resource-control(5)); ``stairs up`` and the
launcher of ``stairs sim run`` and the benchmarks do the same through a
trampoline: ``python -m runtime.supervisor.scheduling [options] -- COMMAND``
sets them on itself, then ``exec``s the command (same pid, so ``READY=1`` and
the watchdog still come from the main process). Settings made before the
exec hold for every thread the daemon starts later (Zenoh's, numba's).

* ``Nice=`` (-20..19): the process' niceness. It weighs the process only
  against processes of its own scheduling group;
* ``CPUWeight=`` (1..10000, default 100): systemd gives each service a
  control group of this weight. Without systemd, each daemon leads its own
  session, and Linux' autogroup scheduling (``kernel.sched_autogroup_enabled``)
  makes each session a group that competes with every other one at equal
  weight whatever its processes' niceness (measured here: a session at nice
  19 still took half a core from a session at nice 0). The weight is
  therefore given to the session's autogroup as the niceness whose weight
  (1024 / 1.25^nice) is nearest: 100 -> 0, 20 -> 7, 10 -> 10, 1 -> 19;
* ``CPUSchedulingPolicy=`` (other, batch, idle, fifo, rr) and
  ``CPUSchedulingPriority=`` (1..99, fifo and rr only);
* ``IOSchedulingClass=`` (realtime, best-effort, idle) and
  ``IOSchedulingPriority=`` (0..7).

Without privileges a process may only lower its own priority: a ``Nice=`` or
``CPUWeight=`` that asks for more than the limit (``RLIMIT_NICE``) allows
keeps the priority inherited and says so on stderr (the unit's log); a
real-time policy or I/O class it is refused fails the start, as under
systemd (exit status 214 and 213). Lowering is always allowed, which is what
the shipped units do: the off-board and best-effort daemons (planner, viz)
yield the CPU to the on-board ones (simulator, gait), which keep the defaults.
"""

from __future__ import annotations

import ctypes
import math
import os
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

CPU_POLICIES = {"other": os.SCHED_OTHER, "batch": os.SCHED_BATCH, "idle": os.SCHED_IDLE,
                "fifo": os.SCHED_FIFO, "rr": os.SCHED_RR}
IO_CLASSES = {"none": 0, "realtime": 1, "best-effort": 2, "idle": 3}
DEFAULT_CPU_WEIGHT = 100  # systemd's
AUTOGROUP_PATH = "/proc/self/autogroup"
AUTOGROUP_RETRY_S = 1.0  # [s] the kernel takes one autogroup change per 0.1 s from non-root
EXIT_NICE = 201  # systemd's exit statuses for a failed set-up step
EXIT_IOPRIO = 213
EXIT_SETSCHEDULER = 214
EXIT_USAGE = 2
_IOPRIO_WHO_PROCESS = 1
_SYS_IOPRIO_SET = {"x86_64": 251, "aarch64": 30, "armv7l": 314, "i686": 289}


class SchedulingError(ValueError):
    """A scheduling setting out of range; names the key and the value."""

    def __init__(self, key: str, value: str, expected: str) -> None:
        self.key = key
        self.value = value
        super().__init__(f"{key}={value}: expected {expected}")


@dataclass(frozen=True)
class ProcessScheduling:
    """What a unit asks of the scheduler; None: leave as inherited."""

    nice: int | None = None  # Nice=, -20..19
    cpu_weight: int | None = None  # CPUWeight=, 1..10000
    policy: str | None = None  # CPUSchedulingPolicy=, a key of CPU_POLICIES
    priority: int | None = None  # CPUSchedulingPriority=, 1..99 (fifo, rr)
    io_class: str | None = None  # IOSchedulingClass=, a key of IO_CLASSES
    io_priority: int | None = None  # IOSchedulingPriority=, 0..7

    @property
    def empty(self) -> bool:
        """Nothing to apply."""
        return all(v is None for v in (self.nice, self.cpu_weight, self.policy, self.priority,
                                       self.io_class, self.io_priority))

    @property
    def autogroup_nice(self) -> int | None:
        """The session's autogroup niceness that stands for ``CPUWeight=``."""
        return None if self.cpu_weight is None else nice_for_weight(self.cpu_weight)

    def options(self) -> list[str]:
        """The trampoline's options for these settings."""
        out: list[str] = []
        for flag, value in (("--nice", self.nice), ("--cpu-weight", self.cpu_weight),
                            ("--policy", self.policy), ("--priority", self.priority),
                            ("--io-class", self.io_class), ("--io-priority", self.io_priority)):
            if value is not None:
                out += [flag, str(value)]
        return out


def nice_for_weight(cpu_weight: int) -> int:
    """The niceness whose CFS weight (1024 / 1.25^nice) is nearest ``cpu_weight`` / 100."""
    nice = round(math.log(DEFAULT_CPU_WEIGHT / cpu_weight) / math.log(1.25))
    return max(-20, min(19, nice))


def _integer(key: str, text: str, low: int, high: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise SchedulingError(key, text, f"an integer {low}..{high}") from None
    if not low <= value <= high:
        raise SchedulingError(key, text, f"an integer {low}..{high}")
    return value


def _choice(key: str, text: str, choices: Mapping[str, int]) -> str:
    if text not in choices:
        raise SchedulingError(key, text, f"one of {', '.join(choices)}")
    return text


def parse_scheduling(values: Mapping[str, str]) -> ProcessScheduling:
    """The settings from a unit's ``[Service]`` values (key -> last value; '' resets).

    Raises:
        SchedulingError: a value out of range, or a priority without a real-time policy.
    """
    def get(key: str) -> str | None:
        text = values.get(key, "").strip()
        return text or None

    nice, weight, policy = get("Nice"), get("CPUWeight"), get("CPUSchedulingPolicy")
    priority, io_class, io_priority = (get("CPUSchedulingPriority"), get("IOSchedulingClass"),
                                       get("IOSchedulingPriority"))
    out = ProcessScheduling(
        nice=None if nice is None else _integer("Nice", nice, -20, 19),
        cpu_weight=None if weight is None else _integer("CPUWeight", weight, 1, 10000),
        policy=None if policy is None else _choice("CPUSchedulingPolicy", policy, CPU_POLICIES),
        priority=None if priority is None else _integer("CPUSchedulingPriority", priority, 1, 99),
        io_class=None if io_class is None else _choice("IOSchedulingClass", io_class,
                                                         IO_CLASSES),
        io_priority=None if io_priority is None else _integer("IOSchedulingPriority",
                                                              io_priority, 0, 7))
    if out.priority is not None and out.policy not in ("fifo", "rr"):
        raise SchedulingError("CPUSchedulingPriority", str(out.priority),
                              "CPUSchedulingPolicy=fifo or rr beside it")
    return out


def wrap_command(scheduling: ProcessScheduling, argv: Sequence[str]) -> list[str]:
    """``argv`` run under ``scheduling`` (through the trampoline), or unchanged if empty."""
    if scheduling.empty:
        return list(argv)
    return [sys.executable, "-m", "runtime.supervisor.scheduling", *scheduling.options(), "--",
            *argv]


# --- the fair scheduler's slice: a latency request any user may make ---------------------

SLICE_ENV = "STAIRS_SCHED_SLICE_US"  # a daemon's slice under the fair scheduler [us]
SLICE_RANGE_US = (100, 100_000)  # [us] what the kernel accepts (0.1-100 ms)
_SYS_SCHED_SETATTR = {"x86_64": 314, "aarch64": 274, "armv7l": 380, "i686": 351}


class _SchedAttr(ctypes.Structure):
    _fields_ = [("size", ctypes.c_uint32), ("sched_policy", ctypes.c_uint32),
                ("sched_flags", ctypes.c_uint64), ("sched_nice", ctypes.c_int32),
                ("sched_priority", ctypes.c_uint32), ("sched_runtime", ctypes.c_uint64),
                ("sched_deadline", ctypes.c_uint64), ("sched_period", ctypes.c_uint64),
                ("sched_util_min", ctypes.c_uint32), ("sched_util_max", ctypes.c_uint32)]


def slice_request_us(environ: Mapping[str, str]) -> int:
    """The slice ``$STAIRS_SCHED_SLICE_US`` asks for [us] (0: not set).

    Raises:
        SchedulingError: not an integer in :data:`SLICE_RANGE_US`.
    """
    text = environ.get(SLICE_ENV, "").strip()
    if not text:
        return 0
    return _integer(SLICE_ENV, text, *SLICE_RANGE_US)


def use_fair_slice(slice_us: int, tid: int = 0) -> str:
    """Ask the fair scheduler (EEVDF, Linux 6.12+) for a slice of ``slice_us`` [us].

    A task with a shorter slice than the one running gets the CPU as soon as it wakes
    (the kernel's PREEMPT_SHORT), instead of after the other's slice (1.4 ms by default
    on this 2-core host), at no cost in CPU share; threads and children inherit it. No
    privileges are needed. ``tid`` 0: the calling thread; ``slice_us`` 0: the kernel's
    default again. Returns '' when it took effect, else why not (an older kernel: the
    daemon runs on with the default slice).
    """
    number = _SYS_SCHED_SETATTR.get(os.uname().machine)
    policy = os.sched_getscheduler(tid)
    if number is None or policy not in (os.SCHED_OTHER, os.SCHED_BATCH):
        return "only for the fair scheduler's policies on a known architecture"
    attr = _SchedAttr(size=ctypes.sizeof(_SchedAttr), sched_policy=policy,
                      sched_nice=os.getpriority(os.PRIO_PROCESS, tid),
                      sched_runtime=slice_us * 1000)
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.syscall(number, tid, ctypes.byref(attr), 0) != 0:
        return os.strerror(ctypes.get_errno())
    return ""


# --- the trampoline: applies the settings to itself, then becomes the command ------------


def _warn(message: str) -> None:
    print(f"scheduling: {message}", file=sys.stderr, flush=True)


def _set_nice(nice: int) -> None:
    current = os.getpriority(os.PRIO_PROCESS, 0)
    try:
        os.setpriority(os.PRIO_PROCESS, 0, nice)
    except PermissionError:
        _warn(f"Nice={nice} is more than this user may ask (RLIMIT_NICE): keeping nice {current}")


def _set_autogroup_nice(nice: int) -> None:
    if not os.path.exists(AUTOGROUP_PATH):
        return  # no autogroups: the process' niceness weighs it against everything
    if os.getsid(0) != os.getpid():  # the autogroup is the session's, shared with its leader
        _warn(f"not a session leader: CPUWeight as autogroup nice {nice} not applied")
        return
    deadline = time.monotonic() + AUTOGROUP_RETRY_S
    while True:
        try:
            with open(AUTOGROUP_PATH, "w") as handle:
                handle.write(str(nice))
            return
        except BlockingIOError:  # EAGAIN: another unprivileged change within 0.1 s
            if time.monotonic() > deadline:
                _warn(f"the session's autogroup stayed at its niceness (kernel busy): "
                      f"CPUWeight as nice {nice} not applied")
                return
            time.sleep(0.02)
        except PermissionError:
            _warn(f"CPUWeight as autogroup nice {nice} is more than this user may ask: kept")
            return


def _set_io(io_class: str | None, io_priority: int | None) -> None:
    number = _SYS_IOPRIO_SET.get(os.uname().machine)
    if number is None:
        raise OSError(f"ioprio_set is not known on {os.uname().machine}")
    klass = IO_CLASSES[io_class or "best-effort"]
    level = 4 if io_priority is None else io_priority  # the kernel's best-effort default
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.syscall(number, _IOPRIO_WHO_PROCESS, 0, (klass << 13) | level) != 0:
        raise OSError(ctypes.get_errno(), os.strerror(ctypes.get_errno()))


def apply(scheduling: ProcessScheduling) -> int:
    """Apply ``scheduling`` to this process; 0, or systemd's exit status for what failed."""
    if scheduling.nice is not None:
        _set_nice(scheduling.nice)
    if scheduling.autogroup_nice is not None:
        _set_autogroup_nice(scheduling.autogroup_nice)
    if scheduling.io_class is not None or scheduling.io_priority is not None:
        try:
            _set_io(scheduling.io_class, scheduling.io_priority)
        except OSError as exc:
            _warn(f"IOSchedulingClass={scheduling.io_class}: {exc}")
            return EXIT_IOPRIO
    if scheduling.policy is not None:
        try:
            os.sched_setscheduler(0, CPU_POLICIES[scheduling.policy],
                                  os.sched_param(scheduling.priority or 0))
        except OSError as exc:
            _warn(f"CPUSchedulingPolicy={scheduling.policy}: {exc.strerror}")
            return EXIT_SETSCHEDULER
    return 0


def _parse_options(words: Sequence[str]) -> tuple[ProcessScheduling, list[str]]:
    flags = {"--nice": "Nice", "--cpu-weight": "CPUWeight", "--policy": "CPUSchedulingPolicy",
             "--priority": "CPUSchedulingPriority", "--io-class": "IOSchedulingClass",
             "--io-priority": "IOSchedulingPriority"}
    values: dict[str, str] = {}
    i = 0
    while i < len(words) and words[i] != "--":
        if i + 1 >= len(words) or words[i] not in flags:
            raise SchedulingError("option", words[i],
                                  f"one of {', '.join(flags)} with a value, then --")
        values[flags[words[i]]] = words[i + 1]
        i += 2
    command = list(words[i + 1:])
    if not command:
        raise SchedulingError("command", "", "a command after --")
    return parse_scheduling(values), command


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m runtime.supervisor.scheduling [options] -- COMMAND...``: apply, then exec."""
    try:
        scheduling, command = _parse_options(list(sys.argv[1:] if argv is None else argv))
    except SchedulingError as exc:
        _warn(str(exc))
        return EXIT_USAGE
    status = apply(scheduling)
    if status:
        return status
    try:
        os.execvp(command[0], command)
    except OSError as exc:
        _warn(f"cannot run {command[0]}: {exc.strerror}")
        return 203  # systemd's EXIT_EXEC
    return 0  # not reached: exec replaced this process


if __name__ == "__main__":
    sys.exit(main())
