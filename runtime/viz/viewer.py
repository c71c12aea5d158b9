"""Where the bridge's recording is watched live: a Rerun viewer started here, or one running.

- ``spawn``: the native viewer in a window on this machine's display;
- ``connect``: a viewer (or ``rerun --serve-grpc``) already running, by URL;
- ``serve``: a web viewer, served by ``rerun --serve-web`` for a browser.

The viewers started here listen on 127.0.0.1 only: Rerun's own
``serve_grpc``/``serve_web_viewer`` bind every interface and take no address,
the ``rerun`` command does (``--bind``). Reach one from another machine through
an SSH tunnel (``ssh -L 9090:127.0.0.1:9090 -L 9876:127.0.0.1:9876 robot-pc``).
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import quote

VIEWER_MODES = ("none", "spawn", "connect", "serve")
BIND = "127.0.0.1"
START_TIMEOUT_S = 15.0  # [s] for a started viewer to accept connections


class ViewerError(RuntimeError):
    """A viewer could not be started or reached; names the mode and the reason."""

    def __init__(self, mode: str, reason: str) -> None:
        self.mode = mode
        self.reason = reason
        super().__init__(f"viewer {mode}: {reason}")


def grpc_url(port: int, host: str = BIND) -> str:
    """The URL a logging SDK connects to for the viewer's gRPC port."""
    return f"rerun+http://{host}:{port}/proxy"


def web_viewer_url(web_port: int, grpc_port: int) -> str:
    """The page to open in a browser for ``serve``."""
    return f"http://{BIND}:{web_port}/?url={quote(grpc_url(grpc_port), safe='')}"


def rerun_executable() -> str:
    """The ``rerun`` viewer binary shipped with rerun-sdk.

    Not the ``rerun`` launcher script beside the interpreter: it runs the binary
    as a child of its own, which outlives a terminated launcher.
    """
    try:
        import rerun_cli

        binary = Path(rerun_cli.__file__).with_name("rerun")
        if binary.exists():
            return str(binary)
    except ImportError:
        pass
    beside = Path(sys.executable).with_name("rerun")
    return str(beside) if beside.exists() else "rerun"


def viewer_command(mode: str, grpc_port: int, web_port: int) -> list[str]:
    """The ``rerun`` command line that starts a viewer for ``spawn`` or ``serve``."""
    common = ["--bind", BIND, "--port", str(grpc_port)]
    if mode == "spawn":
        return [rerun_executable(), *common, "--expect-data-soon"]
    if mode == "serve":
        return [rerun_executable(), "--serve-web", *common, "--web-viewer-port", str(web_port)]
    raise ValueError(f"no viewer to start for mode {mode!r}")


def _port_open(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.settimeout(0.2)
        return sock.connect_ex((BIND, port)) == 0


@dataclass
class Viewer:
    """A viewer to stream to: its gRPC URL, and the process when it was started here."""

    mode: str
    url: str | None
    process: subprocess.Popen[bytes] | None = None
    page: str | None = None  # web page to open (serve)

    @classmethod
    def start(cls, mode: str, *, url: str, grpc_port: int, web_port: int,
              log_path: str | None = None) -> Viewer:
        """Start (spawn, serve) or point at (connect) a viewer; ``none`` streams nowhere.

        Raises:
            ViewerError: no display for ``spawn``, the port is taken, the ``rerun``
                command failed, or it did not listen within ``START_TIMEOUT_S``.
        """
        if mode == "none":
            return cls(mode, None)
        if mode == "connect":
            return cls(mode, url)
        if mode not in VIEWER_MODES:
            raise ViewerError(mode, f"unknown mode (one of {', '.join(VIEWER_MODES)})")
        if mode == "spawn" and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            raise ViewerError(mode, "no display (DISPLAY unset): use viewer=serve for a browser")
        for port in (grpc_port, web_port) if mode == "serve" else (grpc_port,):
            if _port_open(port):
                raise ViewerError(mode, f"port {port} on {BIND} is taken (a viewer already "
                                        f"running? use viewer=connect)")
        command = viewer_command(mode, grpc_port, web_port)
        try:
            if log_path:
                with open(log_path, "ab") as output:
                    process = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=output,
                                               stderr=subprocess.STDOUT, start_new_session=True)
            else:
                process = subprocess.Popen(command, stdin=subprocess.DEVNULL,
                                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                           start_new_session=True)  # its own process group
        except OSError as exc:
            raise ViewerError(mode, f"cannot run rerun ({exc})") from None
        deadline = time.monotonic() + START_TIMEOUT_S
        while not _port_open(grpc_port):
            if process.poll() is not None:
                raise ViewerError(mode, f"rerun exited with code {process.returncode}"
                                        + (f" (see {log_path})" if log_path else ""))
            if time.monotonic() > deadline:
                process.kill()
                raise ViewerError(mode, f"rerun did not listen on {BIND}:{grpc_port} "
                                        f"within {START_TIMEOUT_S:.0f} s")
            time.sleep(0.05)
        page = web_viewer_url(web_port, grpc_port) if mode == "serve" else None
        return cls(mode, grpc_url(grpc_port), process, page)

    def stop(self) -> None:
        """Stop a served web viewer; a spawned window stays open for its user to close."""
        if self.process is None or self.mode != "serve":
            return
        for sig, wait_s in ((signal.SIGTERM, 2.0), (signal.SIGKILL, 2.0)):
            try:
                os.killpg(self.process.pid, sig)  # the viewer and anything it started
            except ProcessLookupError:
                break
            try:
                self.process.wait(timeout=wait_s)
                break
            except subprocess.TimeoutExpired:
                continue
