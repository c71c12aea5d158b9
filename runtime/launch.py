"""Start a set of daemons as child processes, like systemd would, and stop them.

The launcher plays systemd's part for ``stairs sim run`` and the integration
tests: each child gets its own ``NOTIFY_SOCKET`` (a datagram socket the
launcher binds), so readiness is the daemon's own ``READY=1`` rather than a
sleep; stopping sends SIGTERM and escalates to SIGKILL after the grace period.
Every child gets its own loopback port; all of them connect to all the others.
"""

from __future__ import annotations

import logging
import os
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
from typing import IO

log = logging.getLogger("launch")


def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 that is free right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


@dataclass
class DaemonSpec:
    """One child process: a name and the ``stairs`` arguments that start it."""

    name: str
    args: list[str]
    port: int = field(default_factory=free_tcp_port)

    @property
    def endpoint(self) -> str:
        """The loopback endpoint this daemon listens on."""
        return f"tcp/127.0.0.1:{self.port}"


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
        self._tmp = tempfile.TemporaryDirectory(prefix="stairs-launch-")
        self._stopping = threading.Event()
        self._drainer: threading.Thread | None = None

    def bus_overrides(self, spec: DaemonSpec) -> list[str]:
        """``--set`` arguments that put ``spec`` on the stack's private loopback mesh."""
        others = [s.endpoint for s in self.specs if s is not spec]
        connect = ", ".join(f'"{e}"' for e in others)
        return ["--set", f'bus.listen=["{spec.endpoint}"]', "--set", f"bus.connect=[{connect}]",
                "--set", 'bus.zenoh_config=""']

    def start(self, timeout_s: float = 60.0) -> None:
        """Start every child and wait for all READY=1 (or raise LaunchError)."""
        self.log_dir.mkdir(parents=True, exist_ok=True)
        for spec in self.specs:
            notify_path = os.path.join(self._tmp.name, f"{spec.name}.sock")
            notify = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
            notify.bind(notify_path)
            notify.setblocking(False)
            log_path = self.log_dir / f"{spec.name}.log"
            log_file = open(log_path, "wb")  # closed in stop()
            env = dict(os.environ, NOTIFY_SOCKET=notify_path, PYTHONUNBUFFERED="1")
            argv = self.executable + spec.args + self.bus_overrides(spec)
            log.info("starting %s: %s", spec.name, " ".join(spec.args))
            proc = subprocess.Popen(argv, stdout=log_file, stderr=subprocess.STDOUT, env=env,
                                    start_new_session=True)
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
        """Raise LaunchError if a child has died."""
        for child in self.children.values():
            if child.proc.poll() is not None:
                raise LaunchError(child.spec.name, f"died with code {child.proc.returncode}",
                                  child.tail())

    def stop(self, grace_s: float = 3.0) -> dict[str, int | None]:
        """SIGTERM every child, SIGKILL what is left after ``grace_s``; return exit codes."""
        self._stopping.set()
        if self._drainer is not None:
            self._drainer.join(1.0)
        for child in self.children.values():
            if child.proc.poll() is None:
                child.proc.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + grace_s
        codes: dict[str, int | None] = {}
        for name, child in self.children.items():
            try:
                codes[name] = child.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                log.warning("%s did not stop within %.1f s: killing it", name, grace_s)
                os.killpg(child.proc.pid, signal.SIGKILL)
                codes[name] = child.proc.wait()
            child.notify.close()
            child.log_file.close()
        self._tmp.cleanup()
        return codes

    def __enter__(self) -> Stack:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
