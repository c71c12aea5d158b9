"""Start a set of daemons as child processes, like systemd would, and stop them.

The launcher plays systemd's part for ``stairs sim run`` and the integration
tests: each child gets its own ``NOTIFY_SOCKET`` (a datagram socket the
launcher binds), so readiness is the daemon's own ``READY=1`` rather than a
sleep; stopping sends SIGTERM and escalates to SIGKILL after the grace period.
Every child gets its own loopback port; all of them connect to all the others.

Ports come from :func:`free_tcp_port`, which closes the race between "free
now" and the child's bind: a port below the kernel's ephemeral range (which
no outgoing connection or ``bind(0)`` is given), reserved host-wide for the
launching process' lifetime (a byte-range lock per port in one lock file),
and a start that still finds its port taken is tried again on fresh ports.
A start that fails, in :meth:`Stack.start` or ``with Stack(...)``, stops every
child it started before raising.

Each child runs with the CPU and I/O scheduling of its unit file in
``config/systemd`` (``Nice=``, ``CPUWeight=``, ...: :func:`unit_scheduling`,
applied as ``stairs up`` applies them, :mod:`runtime.supervisor.scheduling`):
the best-effort daemons (planner, viz) yield the CPU to the simulator and the
gait loop, as they would under systemd.
"""

from __future__ import annotations

import fcntl
import logging
import os
import random
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, TYPE_CHECKING

from runtime.supervisor.scheduling import ProcessScheduling, wrap_command

if TYPE_CHECKING:
    from runtime.supervisor.units import ServiceUnit

log = logging.getLogger("launch")

UNIT_DIRECTORY = Path(__file__).resolve().parents[1] / "config" / "systemd"


PORT_LOCK_FILE = os.path.join(tempfile.gettempdir(), "stairs-launch-ports.lock")
PORT_RANGE = (20000, 32767)  # below Linux's default ephemeral range (32768-60999)
START_ATTEMPTS = 3  # a stack whose port was taken before its child bound it starts again
_ADDRESS_IN_USE = ("Address already in use", "os error 98")

_port_guard = threading.Lock()
_port_lock_fd: int | None = None  # kept open for the process' life: closing it drops the locks
_ports_handed_out: set[int] = set()


def _port_range() -> tuple[int, int]:
    """Ports the kernel never hands out by itself: those below the ephemeral range."""
    try:
        with open("/proc/sys/net/ipv4/ip_local_port_range") as handle:
            low = int(handle.read().split()[0])
    except (OSError, ValueError, IndexError):
        return PORT_RANGE
    top = min(PORT_RANGE[1], low - 1)
    return (PORT_RANGE[0], top) if top - PORT_RANGE[0] >= 1000 else PORT_RANGE


def _bindable(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        try:
            sock.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1, free now and handed to no one else on this host.

    The port is outside the ephemeral range, so no outgoing connection takes
    it before the child binds it, and reserved (a lock on byte ``port`` of
    :data:`PORT_LOCK_FILE`) until this process exits, so no other launcher
    (another test worker, another user's stack) picks it meanwhile.
    """
    global _port_lock_fd
    low, high = _port_range()
    with _port_guard:
        if _port_lock_fd is None:
            _port_lock_fd = os.open(PORT_LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o666)
        for _ in range(1000):
            port = random.randint(low, high)
            if port in _ports_handed_out:
                continue
            try:
                fcntl.lockf(_port_lock_fd, fcntl.LOCK_EX | fcntl.LOCK_NB, 1, port)
            except OSError:
                continue  # another process holds it
            if _bindable(port):
                _ports_handed_out.add(port)
                return port
            fcntl.lockf(_port_lock_fd, fcntl.LOCK_UN, 1, port)
    raise RuntimeError(f"no free TCP port in {low}-{high} after 1000 tries")


def unit_name(args: Sequence[str]) -> str | None:
    """The unit file that runs ``stairs ARGS`` (``daemon gait`` -> ``stairs-gait.service``)."""
    if len(args) >= 2 and args[0] == "daemon":
        return f"stairs-{args[1]}.service"
    if len(args) >= 2 and args[:2] == ["sim", "serve"]:
        return "stairs-sim.service"
    return None


def _unit(args: Sequence[str], unit_directory: Path) -> ServiceUnit | None:
    from runtime.supervisor.units import ServiceUnit, load_unit

    name = unit_name(args)
    if name is None or not (unit_directory / name).is_file():
        return None
    unit = load_unit(name, [unit_directory], unit_directory.parents[1])
    return unit if isinstance(unit, ServiceUnit) else None


def unit_scheduling(args: Sequence[str], unit_directory: Path = UNIT_DIRECTORY
                    ) -> ProcessScheduling:
    """The scheduling settings of the unit that runs ``stairs ARGS`` (none if it has none).

    Raises:
        runtime.supervisor.units.UnitError: the unit file is there but unreadable or invalid.
    """
    unit = _unit(args, unit_directory)
    return ProcessScheduling() if unit is None else unit.scheduling


def unit_environment(args: Sequence[str], unit_directory: Path = UNIT_DIRECTORY
                     ) -> dict[str, str]:
    """The ``Environment=`` variables of the unit that runs ``stairs ARGS``.

    E.g. the gait's ``STAIRS_SCHED_SLICE_US``, set as systemd and ``stairs up`` set them.
    """
    unit = _unit(args, unit_directory)
    return {} if unit is None else dict(unit.environment)


@dataclass
class DaemonSpec:
    """One child process: a name and the ``stairs`` arguments that start it.

    ``port`` 0 (the default) reserves a free one (:func:`free_tcp_port`); such
    a port is replaced if the child finds it taken. ``scheduling`` and
    ``environment`` None (the default): its unit file's (:func:`unit_scheduling`,
    :func:`unit_environment`).
    """

    name: str
    args: list[str]
    port: int = 0
    scheduling: ProcessScheduling | None = None
    environment: dict[str, str] | None = None
    auto_port: bool = field(default=False, init=False)

    def __post_init__(self) -> None:
        if self.scheduling is None:
            self.scheduling = unit_scheduling(self.args)
        if self.environment is None:
            self.environment = unit_environment(self.args)
        if self.port == 0:
            self.port = free_tcp_port()
            self.auto_port = True

    @property
    def endpoint(self) -> str:
        """The loopback endpoint this daemon listens on."""
        return f"tcp/127.0.0.1:{self.port}"


def _kill_group(pgid: int) -> None:
    try:
        os.killpg(pgid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


class LaunchError(RuntimeError):
    """A child failed to start or died; carries its name and last log lines."""

    def __init__(self, name: str, message: str, log_tail: str = "") -> None:
        self.name = name
        self.log_tail = log_tail
        super().__init__(f"{name}: {message}" + (f" | {log_tail}" if log_tail else ""))


class _Child:
    def __init__(self, spec: DaemonSpec, proc: subprocess.Popen[bytes], notify: socket.socket,
                 notify_path: str, log_file: IO[bytes], log_path: Path) -> None:
        self.spec = spec
        self.proc = proc
        self.notify = notify
        self.notify_path = notify_path
        self.log_file = log_file
        self.log_path = log_path
        self.ready = False
        self.status = ""
        self.stopped = False  # stopped and its socket and log closed

    def poll_notify(self) -> None:
        while True:
            try:
                data = self.notify.recv(4096).decode(errors="replace")
            except (BlockingIOError, OSError):
                return
            for line in data.split("\n"):
                if line == "READY=1":
                    self.ready = True
                elif line.startswith("STATUS="):
                    self.status = line[len("STATUS="):]

    def tail(self, lines: int = 5) -> str:
        try:
            text = self.log_path.read_text(errors="replace").strip().splitlines()
        except OSError:
            return ""
        return " | ".join(text[-lines:])


class Stack:
    """Children started together, each connected to all the others on loopback."""

    def __init__(self, specs: Sequence[DaemonSpec], log_dir: str | os.PathLike[str],
                 executable: Sequence[str] | None = None) -> None:
        self.specs = list(specs)
        self.log_dir = Path(log_dir)
        self.executable = list(executable or [sys.executable, "-m", "runtime.cli"])
        self.children: dict[str, _Child] = {}
        self._tmp: tempfile.TemporaryDirectory[str] | None = None
        self._stopping = threading.Event()
        self._drainer: threading.Thread | None = None

    def bus_overrides(self, spec: DaemonSpec) -> list[str]:
        """``--set`` arguments that put ``spec`` on the stack's private loopback mesh."""
        others = [s.endpoint for s in self.specs if s is not spec]
        connect = ", ".join(f'"{e}"' for e in others)
        return ["--set", f'bus.listen=["{spec.endpoint}"]', "--set", f"bus.connect=[{connect}]",
                "--set", 'bus.zenoh_config=""']

    def start(self, timeout_s: float = 60.0) -> None:
        """Start every child and wait for all READY=1.

        Raises:
            LaunchError: a child exited or was not ready within ``timeout_s``
                [s]; every child started is stopped first. A child that found
                its reserved port taken makes the whole stack start again on
                new ports (up to :data:`START_ATTEMPTS` times).
        """
        for attempt in range(1, START_ATTEMPTS + 1):
            try:
                self._start_once(timeout_s)
                return
            except LaunchError as exc:
                self.stop()
                port_taken = any(text in exc.log_tail for text in _ADDRESS_IN_USE)
                movable = [spec for spec in self.specs if spec.auto_port]
                if attempt == START_ATTEMPTS or not port_taken or not movable:
                    raise
                log.warning("%s: its port was taken before it bound it; starting the stack "
                            "again on new ports (attempt %d)", exc.name, attempt + 1)
                for spec in movable:
                    spec.port = free_tcp_port()
            except BaseException:
                self.stop()  # KeyboardInterrupt, or a child that could not even be spawned
                raise

    def _start_once(self, timeout_s: float) -> None:
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self._tmp = tempfile.TemporaryDirectory(prefix="stairs-launch-")
        self._stopping.clear()
        self.children = {}
        for spec in self.specs:
            notify_path = os.path.join(self._tmp.name, f"{spec.name}.sock")
            notify = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
            notify.bind(notify_path)
            notify.setblocking(False)
            log_path = self.log_dir / f"{spec.name}.log"
            log_file = open(log_path, "wb")  # closed in stop()
            # the unit's Environment= may name PYTHONUNBUFFERED too: later keys win
            env = {**os.environ, **(spec.environment or {}), "NOTIFY_SOCKET": notify_path,
                   "PYTHONUNBUFFERED": "1"}
            argv = wrap_command(spec.scheduling or ProcessScheduling(),
                                self.executable + spec.args + self.bus_overrides(spec))
            log.info("starting %s: %s", spec.name, " ".join(spec.args))
            try:
                proc = subprocess.Popen(argv, stdout=log_file, stderr=subprocess.STDOUT, env=env,
                                        start_new_session=True)
            except BaseException:
                notify.close()
                log_file.close()
                raise
            self.children[spec.name] = _Child(spec, proc, notify, notify_path, log_file,
                                              log_path)
        deadline = time.monotonic() + timeout_s
        self._drainer = threading.Thread(target=self._drain_notify, name="notify", daemon=True)
        self._drainer.start()
        while time.monotonic() < deadline:
            for child in self.children.values():
                if child.proc.poll() is not None:
                    raise LaunchError(child.spec.name,
                                      f"exited with code {child.proc.returncode} during start",
                                      child.tail())
            if all(child.ready for child in self.children.values()):
                log.info("all %d daemons ready", len(self.children))
                return
            time.sleep(0.02)
        late = [name for name, child in self.children.items() if not child.ready]
        raise LaunchError(",".join(late), f"not ready after {timeout_s:.0f} s",
                          " / ".join(self.children[n].tail(3) for n in late))

    def _drain_notify(self) -> None:
        # Read every child's notifications for as long as the stack runs, as systemd
        # does: a supervisor that stops reading would fill the sockets.
        while not self._stopping.is_set():
            for child in list(self.children.values()):
                child.poll_notify()
            self._stopping.wait(0.05)

    def status(self) -> dict[str, str]:
        """The last STATUS= line of each child."""
        return {name: child.status for name, child in self.children.items()}

    def check_alive(self) -> None:
        """Raise LaunchError if a child has died (or the stack was stopped)."""
        for child in self.children.values():
            if child.stopped or child.proc.poll() is not None:
                raise LaunchError(child.spec.name, f"died with code {child.proc.returncode}",
                                  child.tail())

    def stop(self, grace_s: float = 3.0) -> dict[str, int | None]:
        """SIGTERM every child, SIGKILL what is left after ``grace_s``; return exit codes.

        What a child left in its process group (a worker it started) is killed
        with it. The children stay in :attr:`children` (exit codes, logs);
        stopping again does nothing.
        """
        self._stopping.set()
        if self._drainer is not None:
            self._drainer.join(1.0)
            self._drainer = None
        running = {name: c for name, c in self.children.items() if not c.stopped}
        for child in running.values():
            if child.proc.poll() is None:
                child.proc.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + grace_s
        codes: dict[str, int | None] = {}
        for name, child in running.items():
            child.stopped = True
            try:
                codes[name] = child.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                log.warning("%s did not stop within %.1f s: killing it", name, grace_s)
                _kill_group(child.proc.pid)
                codes[name] = child.proc.wait()
            _kill_group(child.proc.pid)  # whatever it left behind in its session
            child.notify.close()
            child.log_file.close()
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None
        return codes

    def __enter__(self) -> Stack:
        self.start()  # stops what it started when it raises
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
