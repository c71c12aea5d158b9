"""Service lifecycle with a real notify socket, real signals and a real Zenoh session."""

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from runtime.service import SdNotifier

FIXTURE = Path(__file__).with_name("daemon_fixture.py")


class NotifySocket:
    """A datagram socket playing systemd's role."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(str(path))
        self.messages: list[str] = []

    def wait_for(self, line: str, timeout: float) -> float:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.sock.settimeout(max(0.01, deadline - time.monotonic()))
            try:
                data = self.sock.recv(4096).decode()
            except TimeoutError:
                break
            self.messages.append(data)
            if line in data.split("\n"):
                return time.monotonic()
        raise AssertionError(f"{line!r} not received in {timeout} s; got {self.messages}")

    def drain(self, duration: float) -> list[str]:
        out: list[str] = []
        deadline = time.monotonic() + duration
        while time.monotonic() < deadline:
            self.sock.settimeout(max(0.01, deadline - time.monotonic()))
            try:
                out.append(self.sock.recv(4096).decode())
            except TimeoutError:
                break
        self.messages += out
        return out

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def notify(tmp_path):
    ns = NotifySocket(tmp_path / "notify.sock")
    yield ns
    ns.close()


def start(mode: str, port: int, notify: NotifySocket, watchdog_usec: int | None = None):
    env = dict(os.environ, NOTIFY_SOCKET=str(notify.path), PYTHONUNBUFFERED="1")
    if watchdog_usec is not None:
        env["WATCHDOG_USEC"] = str(watchdog_usec)
    return subprocess.Popen([sys.executable, str(FIXTURE), str(port), mode], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_ready_watchdog_and_clean_stop_on_signal(notify, free_port, signum):
    proc = start("ok", free_port, notify, watchdog_usec=200_000)
    try:
        notify.wait_for("READY=1", timeout=20)
        pings = [m for m in notify.drain(0.8) if "WATCHDOG=1" in m]
        assert len(pings) >= 4, "watchdog fed at half of WATCHDOG_USEC (every 0.1 s)"
        sent = time.monotonic()
        proc.send_signal(signum)
        notify.wait_for("STOPPING=1", timeout=2)
        proc.wait(timeout=2.5)
        assert time.monotonic() - sent < 2.5
        assert proc.returncode == 0
        err = proc.stderr.read() if proc.stderr else ""
        assert "stopping:" in err and signal.Signals(signum).name in err
        for line in err.strip().splitlines():
            assert "Traceback" not in line
    finally:
        proc.kill()
        proc.wait()


def test_stalled_loop_stops_feeding_the_watchdog(notify, free_port):
    proc = start("stall", free_port, notify, watchdog_usec=200_000)
    try:
        notify.wait_for("READY=1", timeout=20)
        time.sleep(1.5)  # the loop hangs 0.5 s after start; pings stop 0.4 s later
        notify.drain(0.01)  # what was sent before the stall was noticed
        later = notify.drain(0.8)
        assert not [m for m in later if "WATCHDOG=1" in m], "no pings from a hung loop"
    finally:
        proc.kill()
        proc.wait()


def test_failing_setup_exits_nonzero_and_says_why(notify, free_port):
    proc = start("fail", free_port, notify)
    _out, err = proc.communicate(timeout=20)
    assert proc.returncode == 1
    assert "setup failed on purpose" in err
    assert not [m for m in notify.messages if "READY=1" in m]


def test_notifier_abstract_socket_and_no_socket():
    name = f"stairs-test-{os.getpid()}"
    server = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    server.bind("\0" + name)
    try:
        notifier = SdNotifier({"NOTIFY_SOCKET": "@" + name, "WATCHDOG_USEC": "4000000"})
        assert notifier.watchdog_interval_s == pytest.approx(2.0)
        assert notifier.status("hello")
        server.settimeout(1)
        assert server.recv(100) == b"STATUS=hello"
    finally:
        server.close()
    quiet = SdNotifier({})
    assert not quiet.enabled and not quiet.ready()
    other_pid = SdNotifier({"WATCHDOG_USEC": "100", "WATCHDOG_PID": "1"})
    assert other_pid.watchdog_interval_s is None


def test_notifier_never_blocks_on_a_supervisor_that_stopped_reading(tmp_path):
    path = tmp_path / "full.sock"
    server = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    server.bind(str(path))
    try:
        notifier = SdNotifier({"NOTIFY_SOCKET": str(path)})
        started = time.monotonic()
        results = [notifier.status("x" * 200) for _ in range(5000)]
        assert time.monotonic() - started < 2.0
        assert results[0] and not all(results), "the full socket drops, it does not block"
    finally:
        server.close()
