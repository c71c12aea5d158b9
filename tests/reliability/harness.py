"""Daemons as child processes under a test's own supervisor (systemd's part), for fault tests.

Each :class:`DaemonProcess` is one ``stairs`` daemon started with its own
``NOTIFY_SOCKET`` (a datagram socket bound here), so readiness is its own
``READY=1`` and the watchdog pings it sends can be counted; :meth:`stop`
sends a signal and measures how long the process takes to exit. Every wait
is bounded, and a child still running at the end is killed: nothing outlives
the test or benchmark that started it. Used by ``tests/reliability`` and
``bench/faults.py``.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

from runtime.launch import unit_environment, unit_scheduling
from runtime.supervisor.scheduling import ProcessScheduling, wrap_command

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "config"
STAIRS = [sys.executable, "-m", "runtime.cli"]


def free_port() -> int:
    """A loopback TCP port free right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def wait_until(predicate: Callable[[], Any], timeout: float, what: str,
               period: float = 0.02) -> Any:
    """Poll ``predicate`` until it is truthy (its value) or ``timeout`` [s] (AssertionError)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(period)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


@contextmanager
def gait_in_process(ready_timeout_s: float = 60.0) -> Iterator[tuple[Any, Any]]:
    """The gait daemon (config/gait.toml) run in this process on a free loopback port, ready.

    Yields ``(daemon, session)``: the daemon, and a client session connected to it.
    On exit the daemon is asked to stop and the session closed; AssertionError if the
    daemon's thread has not ended 10 s later.
    """
    from runtime.config import load_config
    from runtime.daemons.gait import GaitDaemon, GaitDaemonConfig
    from runtime.service import BusConfig, open_session

    config = load_config(GaitDaemonConfig, "config/gait.toml", [
        f'bus.listen=["tcp/127.0.0.1:{free_port()}"]', 'bus.zenoh_config=""'])
    daemon = GaitDaemon(config)
    thread = threading.Thread(target=daemon.run, daemon=True)
    thread.start()
    session = open_session(BusConfig(connect=tuple(config.bus.listen)))
    try:
        wait_until(lambda: daemon.state_word == "ready", ready_timeout_s, "gait ready")
        yield daemon, session
    finally:
        daemon.request_stop("test over")
        thread.join(10.0)
        session.close()
    assert not thread.is_alive(), "the gait daemon did not stop within 10 s"


def bus_overrides(port: int, peers: Sequence[int]) -> list[str]:
    """``--set`` arguments: listen on ``port``, connect to ``peers``, no Zenoh config file."""
    connect = ", ".join(f'"tcp/127.0.0.1:{p}"' for p in peers)
    return ["--set", f'bus.listen=["tcp/127.0.0.1:{port}"]', "--set", f"bus.connect=[{connect}]",
            "--set", 'bus.zenoh_config=""']


class DaemonProcess:
    """One daemon child with its notify socket; every wait bounded."""

    def __init__(self, name: str, args: Sequence[str], port: int, log_dir: Path,
                 peers: Sequence[int] = (), watchdog_usec: int | None = None,
                 env: dict[str, str] | None = None, prefix: Sequence[str] = (),
                 bus_args: Sequence[str] | None = None,
                 scheduling: ProcessScheduling | None = None) -> None:
        """``prefix`` runs the command under another (``ip netns exec NS``); ``bus_args``
        replace the loopback mesh's ``--set bus.*`` arguments; ``scheduling`` None: the
        daemon's unit file's (``Nice=``, ``CPUWeight=``, ..., and its ``Environment=``, as
        ``stairs up`` applies them), ``ProcessScheduling()``: the scheduling and
        environment inherited."""
        self.name = name
        self.port = port
        self.args = list(args) + (list(bus_args) if bus_args is not None
                                  else bus_overrides(port, peers))
        self._tmp = tempfile.TemporaryDirectory(prefix=f"stairs-{name}-")
        self.notify_path = os.path.join(self._tmp.name, "notify.sock")
        self.notify = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.notify.bind(self.notify_path)
        self.notify.settimeout(0.05)
        self.log_path = Path(log_dir) / f"{name}.log"
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        self._log: IO[bytes] = open(self.log_path, "ab")  # closed in close()
        unit_env = unit_environment(args) if scheduling is None else {}
        # later keys win: the unit's Environment=, then ours, then the caller's
        environ = {**os.environ, **unit_env, "NOTIFY_SOCKET": self.notify_path,
                   "PYTHONUNBUFFERED": "1", **(env or {})}
        environ.pop("WATCHDOG_USEC", None)
        environ.pop("WATCHDOG_PID", None)
        if watchdog_usec is not None:
            environ["WATCHDOG_USEC"] = str(watchdog_usec)
        self.messages: list[tuple[float, str]] = []  # (monotonic arrival, line)
        self._lock = threading.Lock()
        self.scheduling = unit_scheduling(args) if scheduling is None else scheduling
        command = wrap_command(self.scheduling, [*STAIRS, *self.args])
        self.proc = subprocess.Popen([*prefix, *command], cwd=ROOT, env=environ,
                                     stdout=self._log, stderr=subprocess.STDOUT,
                                     start_new_session=True)
        self._reading = True
        self._reader = threading.Thread(target=self._read_notify, daemon=True)
        self._reader.start()

    def _read_notify(self) -> None:
        while self._reading:
            try:
                data = self.notify.recv(4096).decode(errors="replace")
            except (TimeoutError, BlockingIOError):
                continue
            except OSError:
                return
            now = time.monotonic()
            with self._lock:
                self.messages += [(now, line) for line in data.split("\n")]

    def lines(self, prefix: str, since: float = 0.0) -> list[float]:
        """Arrival times of notify lines starting with ``prefix`` after ``since``."""
        with self._lock:
            return [t for t, line in self.messages if line.startswith(prefix) and t >= since]

    def status_line(self) -> str:
        """The last ``STATUS=`` line."""
        with self._lock:
            found = [line for _t, line in self.messages if line.startswith("STATUS=")]
        return found[-1][len("STATUS="):] if found else ""

    def wait_ready(self, timeout: float = 120.0) -> float:
        """Wait for ``READY=1``; its arrival time. Raises with the log tail if the child dies."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.lines("READY=1"):
                return self.lines("READY=1")[0]
            if self.proc.poll() is not None:
                raise AssertionError(f"{self.name} exited with {self.proc.returncode} before "
                                     f"READY: {self.tail()}")
            time.sleep(0.02)
        raise AssertionError(f"{self.name} not ready after {timeout} s: {self.tail()}")

    def stop(self, signum: int = signal.SIGTERM, timeout: float = 10.0) -> float:
        """Send ``signum``; [s] until the process exited (``timeout`` + kill if it does not)."""
        sent = time.monotonic()
        if self.proc.poll() is None:
            self.proc.send_signal(signum)
        try:
            self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.kill()
            return float("inf")
        return time.monotonic() - sent

    def kill(self) -> None:
        """SIGKILL the child's process group (it and anything it started)."""
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            self.proc.wait(10)

    def tail(self, lines: int = 8) -> str:
        """The last lines of the child's log."""
        self._log.flush()
        text = self.log_path.read_text(errors="replace").strip().splitlines()
        return " | ".join(text[-lines:])

    def log_text(self) -> str:
        """The child's whole log."""
        self._log.flush()
        return self.log_path.read_text(errors="replace")

    def close(self) -> None:
        """Kill the child if it still runs and release the socket."""
        self.kill()
        self._reading = False
        self._reader.join(1.0)
        self.notify.close()
        self._log.close()
        self._tmp.cleanup()


def sim_args(scenario: str, clock: str = "live", camera: bool = False,
             extra: Sequence[str] = ()) -> list[str]:
    """``stairs sim serve`` on ``scenario``."""
    args = ["sim", "serve", "--config", str(CONFIG / "sim.toml"), "--scenario", scenario,
            "--clock", clock]
    if not camera:
        args += ["--set", "camera.enabled=false"]
    return args + list(extra)


def gait_args(start: Sequence[float] = (0.0, 0.0, 0.0, 0.0), extra: Sequence[str] = ()
              ) -> list[str]:
    """``stairs daemon gait`` with the shipped config, standing at ``start``."""
    start_text = "[" + ", ".join(f"{v:.6f}" for v in start) + "]"
    return ["daemon", "gait", "--config", str(CONFIG / "gait.toml"), "--set",
            f"start={start_text}", *extra]


def planner_args(map_file: str | None = None, extra: Sequence[str] = ()) -> list[str]:
    """``stairs daemon planner`` with the shipped config (on a map file when given)."""
    args = ["daemon", "planner", "--config", str(CONFIG / "planner.toml")]
    if map_file is not None:
        args += ["--set", "map_source=file", "--set", f"map_file={map_file}",
                 "--set", "planner.feasibility.flatness_tolerance=0.0"]
    return args + list(extra)


def viz_args(recording: str, extra: Sequence[str] = ()) -> list[str]:
    """``stairs daemon viz`` writing ``recording``."""
    return ["daemon", "viz", "--config", str(CONFIG / "viz.toml"), "--set",
            f"recording={recording}", *extra]


def standing_robot_state(tick: int) -> Any:
    """A RobotState of the NAO standing in its stand posture (what the sim sends at rest)."""
    import numpy as np

    from protocol import RobotState
    from robot_sim import model

    n = len(model.JOINT_NAMES)
    return RobotState(tick=tick, joint_names=list(model.JOINT_NAMES),
                      joint_positions=model.STAND_POSTURE.copy(), joint_velocities=np.zeros(n),
                      base_position=np.array([0.0, 0.0, 0.33]),
                      base_orientation=np.array([0.0, 0.0, 0.0, 1.0]),
                      imu_orientation=np.array([0.0, 0.0, 0.0, 1.0]),
                      imu_angular_velocity=np.zeros(3),
                      imu_linear_acceleration=np.array([0.0, 0.0, 9.81]),
                      left_fsr=np.full(4, 12.0), right_fsr=np.full(4, 12.0),
                      left_contact=True, right_contact=True)


class NotifyListener:
    """A datagram socket in systemd's place for an in-process daemon (``SdNotifier``)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(str(path))
        self.sock.settimeout(0.05)
        self.pings: list[float] = []  # monotonic arrival of each WATCHDOG=1
        self._reading = True
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        while self._reading:
            try:
                data = self.sock.recv(4096).decode(errors="replace")
            except (TimeoutError, BlockingIOError):
                continue
            except OSError:
                return
            if "WATCHDOG=1" in data.split("\n"):
                self.pings.append(time.monotonic())

    def pings_between(self, start: float, end: float) -> int:
        """WATCHDOG=1 datagrams that arrived in [start, end] (monotonic [s])."""
        return sum(1 for t in self.pings if start <= t <= end)

    def notifier(self, watchdog_usec: int) -> Any:
        """An SdNotifier sending here with the given watchdog period."""
        from runtime.service import SdNotifier

        return SdNotifier({"NOTIFY_SOCKET": str(self.path), "WATCHDOG_USEC": str(watchdog_usec)})

    def close(self) -> None:
        """Stop reading and release the socket."""
        self._reading = False
        self._thread.join(1.0)
        self.sock.close()
