"""The small base every daemon stands on: lifecycle, sd_notify, signals, logging, bus.

- sd_notify without libsystemd: ``READY=1``, ``STATUS=...``, ``WATCHDOG=1`` at
  half of ``WATCHDOG_USEC`` and ``STOPPING=1`` as datagrams to ``$NOTIFY_SOCKET``
  (a leading ``@`` names an abstract socket).
- The watchdog is fed only while every loop of the daemon reports progress
  (:class:`WorkerProgress`: the main loop and each worker thread the daemon
  watches, :meth:`Service.alive`); one hung loop stops the pings and systemd
  restarts the daemon. A loop about to run one long bounded operation (a plan)
  says so with :meth:`Service.busy` and its budget; past the budget it counts
  as hung.
- SIGTERM and SIGINT set a stop event; :meth:`Service.run` then tears down and
  returns within :data:`STOP_TIMEOUT_S` (teardown steps share one deadline,
  :meth:`Service.stop_time_left`).
- Logs go to stderr, one line per event; under journald (``JOURNAL_STREAM``)
  each line carries its syslog priority prefix instead of a timestamp.
- The Zenoh session is opened from the daemon's ``[bus]`` configuration.
- Scheduling, as a robot runs its control loop: ``$STAIRS_RT_PRIORITY`` (1-99, set
  in a unit's ``Environment=``, as systemd's ``CPUSchedulingPolicy=fifo`` +
  ``CPUSchedulingPriority=`` would) puts the daemon's threads, Zenoh's included,
  under SCHED_FIFO before the session opens; what start-up allocated (numba,
  pinocchio, maps) is frozen out of the garbage collector's walks
  (``gc.freeze``) before the main loop.
"""

from __future__ import annotations

import gc
import logging
import os
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import FrameType
from typing import Any

from protocol.errors import ConfigError
from runtime.config import param
from runtime.supervisor.scheduling import SchedulingError, slice_request_us, use_fair_slice
from runtime.worker_progress import WorkerProgress

STOP_TIMEOUT_S = 2.0  # [s] SIGTERM to exit, systemd's TimeoutStopSec is larger
# [s] what teardown and the session's close may take of it: the main loop's last step
# (<= 0.1 s) comes before, the interpreter's exit after (0.5-0.9 s with numba and Zenoh
# loaded, measured on the planner)
TEARDOWN_BUDGET_S = 1.0
MAIN_LOOP = "main"  # the worker name of the main loop in WorkerProgress
RT_PRIORITY_ENV = "STAIRS_RT_PRIORITY"  # SCHED_FIFO priority of a daemon's threads (1-99)

_SYSLOG_PRIORITY = {logging.DEBUG: 7, logging.INFO: 6, logging.WARNING: 4,
                    logging.ERROR: 3, logging.CRITICAL: 2}


class SdNotifier:
    """Send sd_notify datagrams to ``$NOTIFY_SOCKET`` (silently a no-op without one)."""

    def __init__(self, environ: Mapping[str, str] | None = None) -> None:
        env = os.environ if environ is None else environ
        path = env.get("NOTIFY_SOCKET", "")
        self._address: str | bytes | None = None
        if path:
            self._address = ("\0" + path[1:]) if path.startswith("@") else path
        self._socket: socket.socket | None = None
        self._lock = threading.Lock()
        usec = env.get("WATCHDOG_USEC", "")
        pid = env.get("WATCHDOG_PID", "")
        self.watchdog_usec: int | None = None
        if usec.isdigit() and int(usec) > 0 and (not pid or pid == str(os.getpid())):
            self.watchdog_usec = int(usec)

    @property
    def enabled(self) -> bool:
        """Whether a notify socket was given."""
        return self._address is not None

    @property
    def watchdog_interval_s(self) -> float | None:
        """Ping period [s]: half of ``WATCHDOG_USEC``, or None when no watchdog is set."""
        return None if self.watchdog_usec is None else self.watchdog_usec / 2e6

    def send(self, *lines: str) -> bool:
        """Send one datagram of ``KEY=VALUE`` lines; False when it could not be sent."""
        if self._address is None:
            return False
        payload = "\n".join(lines).encode()
        with self._lock:
            try:
                if self._socket is None:
                    self._socket = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
                # Never block the daemon on its supervisor: a full socket drops the message.
                self._socket.sendto(payload, socket.MSG_DONTWAIT, self._address)
            except OSError:  # BlockingIOError (full), ConnectionRefused (no listener), ...
                return False
        return True

    def ready(self, status: str = "") -> bool:
        """Tell systemd start-up is complete."""
        return self.send("READY=1", *([f"STATUS={status}"] if status else []))

    def status(self, text: str) -> bool:
        """Set the status line shown by ``systemctl status``."""
        return self.send(f"STATUS={text}")

    def watchdog(self) -> bool:
        """Feed the watchdog."""
        return self.send("WATCHDOG=1")

    def stopping(self) -> bool:
        """Tell systemd the daemon is shutting down."""
        return self.send("STOPPING=1")

    def close(self) -> None:
        """Close the socket."""
        with self._lock:
            if self._socket is not None:
                self._socket.close()
                self._socket = None


class _LineFormatter(logging.Formatter):
    def __init__(self, journald: bool) -> None:
        super().__init__()
        self.journald = journald

    def format(self, record: logging.LogRecord) -> str:
        message = record.getMessage().replace("\n", " | ")
        if record.exc_info:
            message += " | " + self.formatException(record.exc_info).replace("\n", " | ")
        if self.journald:
            priority = _SYSLOG_PRIORITY.get(record.levelno, 6)
            return f"<{priority}>{record.name}: {message}"
        stamp = time.strftime("%H:%M:%S", time.localtime(record.created))
        return f"{stamp}.{int(record.msecs):03d} {record.levelname:<7} {record.name}: {message}"


def setup_logging(level: str = "INFO") -> None:
    """One line per event on stderr; journald priority prefixes when under journald."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(_LineFormatter(journald=bool(os.environ.get("JOURNAL_STREAM"))))
    root = logging.getLogger()
    root.handlers[:] = [handler]
    root.setLevel(level.upper())


@dataclass
class BusConfig:
    """Where a daemon's Zenoh session connects (the ``[bus]`` table of every daemon config)."""

    robot: str = param("nao", doc="robot name, the <robot> segment of every key expression")
    zenoh_config: str = param("", doc="path to a Zenoh json5 config; '' = the settings below")
    mode: str = param("peer", choices=("peer", "client", "router"))
    listen: tuple[str, ...] = param(default_factory=tuple, doc="e.g. tcp/127.0.0.1:7447")
    connect: tuple[str, ...] = param(default_factory=tuple, doc="e.g. tcp/127.0.0.1:7447")
    multicast_scouting: bool = param(False, doc="off: only loopback/explicit endpoints")
    shared_memory: bool = param(True, doc="zero-copy between processes on one host")
    credentials: str = param("", doc="file with this daemon's user:password line (secured "
                             "configs; runtime/access.py); '' = none")
    users: str = param("", doc="file of user:password lines this daemon accepts from peers "
                       "connecting to it; '' = the Zenoh config's own")
    certificate: str = param("", doc="this daemon's TLS certificate (its common name is its "
                             "identity); '' = NAME.pem beside the credentials file, if any")
    private_key: str = param("", doc="the certificate's key; '' = NAME.key beside the "
                             "credentials file")
    root_ca: str = param("", doc="the CA certificate peers are trusted by; '' = ca.pem beside "
                         "the credentials file")

    def validate(self) -> None:
        """Check endpoint syntax."""
        for name in ("listen", "connect"):
            for endpoint in getattr(self, name):
                proto, _, address = endpoint.partition("/")
                if proto not in ("tcp", "udp", "unixsock-stream", "tls", "quic") or not address:
                    raise ConfigError(f"bad endpoint {endpoint!r} (want e.g. tcp/127.0.0.1:7447)",
                                      field=name)


def zenoh_config(bus: BusConfig, base_dir: str = "") -> Any:
    """Build a ``zenoh.Config`` from the bus settings (file first, then the fields)."""
    import json

    import zenoh

    from runtime.access import apply_identity, use_tls_links

    if bus.zenoh_config:
        path = bus.zenoh_config
        if base_dir and not os.path.isabs(path):
            path = os.path.join(base_dir, path)
        try:
            config = zenoh.Config.from_file(path)
        except Exception as exc:  # zenoh raises its own ZError with a message
            raise ConfigError(f"cannot load Zenoh config {path}: {exc}",
                              field="bus.zenoh_config") from None
    else:
        config = zenoh.Config()
        config.insert_json5("mode", json.dumps(bus.mode))
        config.insert_json5("scouting/multicast/enabled", json.dumps(bus.multicast_scouting))
        config.insert_json5("transport/shared_memory/enabled", json.dumps(bus.shared_memory))
    identity = apply_identity(config, credentials=bus.credentials, users=bus.users,
                              certificate=bus.certificate, private_key=bus.private_key,
                              root_ca=bus.root_ca, base_dir=base_dir)
    if bus.listen:
        config.insert_json5("listen/endpoints", json.dumps(list(bus.listen)))
    if bus.connect:
        config.insert_json5("connect/endpoints", json.dumps(list(bus.connect)))
    use_tls_links(config, identity)  # with a certificate every link is TLS, ours included
    return config


def open_session(bus: BusConfig, base_dir: str = "") -> Any:
    """Open the Zenoh session described by ``bus``."""
    import zenoh

    return zenoh.open(zenoh_config(bus, base_dir))


def realtime_priority(environ: Mapping[str, str]) -> int:
    """The SCHED_FIFO priority ``$STAIRS_RT_PRIORITY`` asks for (0: not set, normal scheduling).

    Raises:
        ConfigError: Not an integer from 1 to 99.
    """
    text = environ.get(RT_PRIORITY_ENV, "").strip()
    if not text:
        return 0
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 1 <= value <= 99:
        raise ConfigError(f"must be an integer from 1 to 99, got {text!r}", field=RT_PRIORITY_ENV)
    return value


def use_realtime_scheduling(priority: int) -> str:
    """Run the calling thread, and the threads it starts from now on, under SCHED_FIFO.

    Returns:
        '' when it took effect, else why not (no permission: the daemon runs on, as before).
    """
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError) as exc:  # EPERM without CAP_SYS_NICE; not Linux
        return str(exc)
    return ""


class Service:
    """Lifecycle of one daemon: start, READY, loop with watchdog, clean stop.

    Subclasses override :meth:`setup` (declare publishers/subscribers, using
    ``self.session``), :meth:`step` (one iteration of the main loop, called
    until stop; it must return within a watchdog period) and :meth:`teardown`
    (which must return by :meth:`stop_time_left`). A worker thread of the
    daemon is watched with :meth:`watch` and reports each iteration with
    ``alive(name)``.
    """

    def __init__(self, name: str, bus: BusConfig | None = None, *, base_dir: str = "",
                 notifier: SdNotifier | None = None,
                 session_factory: Callable[[BusConfig, str], Any] | None = open_session) -> None:
        self.name = name
        self.bus_config = bus if bus is not None else BusConfig()
        self.base_dir = base_dir
        self.log = logging.getLogger(name)
        self.notifier = notifier if notifier is not None else SdNotifier()
        self.stop_event = threading.Event()
        self.session: Any = None
        self._session_factory = session_factory
        self.progress = WorkerProgress()
        self.progress.watch(MAIN_LOOP)
        self._watchdog_thread: threading.Thread | None = None
        self.started_at = time.monotonic()
        self._stop_deadline: float | None = None  # [s] monotonic; set when teardown starts
        self._abandoned: list[str] = []  # what outlived the stop budget (a thread, the session)
        self.watchdog_pings = 0  # WATCHDOG=1 sent
        self.watchdog_withheld = 0  # watchdog periods with a stalled loop (no ping)

    # --- for subclasses -------------------------------------------------
    def setup(self) -> None:
        """Declare the daemon's bus entities (after the session is open)."""

    def step(self) -> None:
        """One iteration of the main loop; the default waits for the stop event."""
        self.stop_event.wait(0.1)

    def teardown(self) -> None:
        """Release what :meth:`setup` declared (the session is closed afterwards)."""

    # --- lifecycle ------------------------------------------------------
    def alive(self, worker: str = MAIN_LOOP) -> None:
        """Report progress of the main loop or of a watched worker thread."""
        self.progress.beat(worker)

    def watch(self, worker: str) -> None:
        """Feed the watchdog only while ``worker`` too reports progress (``alive(worker)``)."""
        self.progress.watch(worker)

    def unwatch(self, worker: str) -> None:
        """``worker`` ended on purpose: no longer a condition of the watchdog."""
        self.progress.unwatch(worker)

    def busy(self, worker: str, budget_s: float, cpu: bool = False) -> Any:
        """Context: ``worker`` runs one operation bounded by ``budget_s`` [s] (no beats needed).

        ``cpu``: of the calling thread's CPU time (:meth:`WorkerProgress.busy`).
        """
        return self.progress.busy(worker, budget_s, cpu)

    def abandon(self, what: str) -> None:
        """``what`` (a thread) is still running past the stop budget: the exit will not wait."""
        self._abandoned.append(what)

    def stop_time_left(self) -> float:
        """[s] left of the shutdown budget (teardown steps join and wait at most this long)."""
        if self._stop_deadline is None:
            return TEARDOWN_BUDGET_S
        return max(0.0, self._stop_deadline - time.monotonic())

    def request_stop(self, reason: str = "") -> None:
        """Ask the main loop to end (thread- and signal-safe)."""
        if reason and not self.stop_event.is_set():
            self.log.info("stopping: %s", reason)
        self.stop_event.set()

    def _on_signal(self, signum: int, _frame: FrameType | None) -> None:
        self.request_stop(signal.Signals(signum).name)

    def _watchdog_loop(self, interval_s: float) -> None:
        reported: set[str] = set()
        while not self.stop_event.wait(interval_s):
            # Feed only while every loop made progress within the full watchdog period.
            stalled = self.progress.stalled(2.0 * interval_s)
            if not stalled:
                self.notifier.watchdog()
                self.watchdog_pings += 1
                reported.clear()
                continue
            self.watchdog_withheld += 1
            if set(stalled) != reported:  # once per stall, not every period
                reported = set(stalled)
                self.log.warning("watchdog not fed: %s", ", ".join(
                    f"{name} loop stalled for {age:.1f} s"
                    for name, age in sorted(stalled.items())))

    def install_signal_handlers(self) -> None:
        """Route SIGTERM and SIGINT to :meth:`request_stop` (main thread only)."""
        signal.signal(signal.SIGTERM, self._on_signal)
        signal.signal(signal.SIGINT, self._on_signal)

    def run(self) -> int:
        """Run until SIGTERM/SIGINT or :meth:`request_stop`; return the exit code."""
        if threading.current_thread() is threading.main_thread():
            self.install_signal_handlers()
        exit_code = 0
        main = threading.current_thread() is threading.main_thread()
        try:
            priority = realtime_priority(os.environ) if main else 0
            slice_us = slice_request_us(os.environ) if main and not priority else 0
        except (ConfigError, SchedulingError) as exc:  # before anything is started
            self.log.error("%s", exc)
            return 2
        try:
            if slice_us:  # a latency request, no privileges needed; Zenoh's threads inherit it
                refused = use_fair_slice(slice_us)
                if refused:
                    self.log.warning("scheduler slice %d us refused (%s)", slice_us, refused)
                else:
                    self.log.info("scheduler slice %d us", slice_us)
            if priority:
                # before the session opens: Zenoh's threads inherit the policy
                refused = use_realtime_scheduling(priority)
                if refused:
                    self.log.warning("SCHED_FIFO %d refused (%s): normal scheduling", priority,
                                     refused)
                else:
                    self.log.info("SCHED_FIFO priority %d", priority)
            if self._session_factory is not None:
                self.session = self._session_factory(self.bus_config, self.base_dir)
            self.setup()
            if main:
                gc.freeze()  # start-up's objects: no longer walked by each collection
            interval = self.notifier.watchdog_interval_s
            if interval is not None:
                self._watchdog_thread = threading.Thread(
                    target=self._watchdog_loop, args=(interval,), name="watchdog", daemon=True)
                self._watchdog_thread.start()
            self.notifier.ready(status=f"{self.name} running")
            self.log.info("ready (robot %s)", self.bus_config.robot)
            while not self.stop_event.is_set():
                self.step()
                self.alive()
        except ConfigError as exc:
            self.log.error("%s", exc)
            exit_code = 2
        except Exception:
            self.log.exception("fatal error")
            exit_code = 1
        finally:
            self.stop_event.set()
            self.notifier.stopping()
            self._shutdown()
        if threading.current_thread() is threading.main_thread():
            # The daemon's process: everything it holds is released (teardown, the
            # session's close, logs flushed below). The interpreter's finalisation would
            # only free memory and unload modules, 0.5-0.9 s with numba and Zenoh loaded
            # and over 1 s at a load average of 8 (the planner's SIGTERM-to-exit reached
            # 2.1 s); with a thread still inside native code (Zenoh's close, a compiled
            # plan) it would end it with a forced unwind through native frames, which
            # aborts ("FATAL: exception not rethrown", exit 134). Leave now, with the exit
            # code. (In-process runs, on another thread, return normally.)
            if self._abandoned:
                self.log.info("exiting without finalisation (%s still running)",
                              ", ".join(self._abandoned))
            logging.shutdown()
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(exit_code)
        return exit_code

    def _shutdown(self) -> None:
        deadline = time.monotonic() + TEARDOWN_BUDGET_S
        self._stop_deadline = deadline
        try:
            self.teardown()
        except Exception:
            self.log.exception("teardown failed")
        if self.session is not None:
            closer = threading.Thread(target=self.session.close, daemon=True)
            closer.start()
            closer.join(max(0.0, deadline - time.monotonic()))
            if closer.is_alive():
                self.abandon("the Zenoh session's close")
                self.log.warning("zenoh session did not close in time: exiting without it")
        if self._watchdog_thread is not None:
            self._watchdog_thread.join(0.1)
        self.log.info("stopped after %.1f s", time.monotonic() - self.started_at)
        self.notifier.close()
