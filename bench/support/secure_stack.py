"""The secured stack of the access trials: planner, gait and simulator on the shipped TLS config.

The shipped ``config/zenoh/secure-local.json5`` with credentials made here
(``runtime.credentials``: a CA, a certificate and a password per identity), its
endpoints moved to free loopback ports; the daemons are subprocesses (lockstep
simulator without camera, the planner on the scenario's ground-truth map).
:meth:`SecureStack.intruder_session` opens the sessions of the four intruders
``bench/support/access_trials.py`` sends from. Loopback only; every wait is bounded.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]  # bench/support/ -> the checkout
sys.path.insert(0, str(ROOT))

from protocol.mapfile import save_map  # noqa: E402
from protocol.scenario import load_scenario  # noqa: E402
from runtime.credentials import make_credentials  # noqa: E402
from runtime.service import BusConfig, open_session, zenoh_config  # noqa: E402

SECURE_LOCAL = ROOT / "config" / "zenoh" / "secure-local.json5"
SCENARIO = ROOT / "config" / "scenarios" / "simple-staircase-4cm.toml"
IDENTITIES = ("planner", "gait", "sim", "viz", "operator", "guest")  # guest: no client
SHIPPED_PORTS = {"planner": 7447, "gait": 7448, "sim": 7449, "viz": 7450}


class TrialError(RuntimeError):
    """The trial could not be run (a daemon did not start, a port was taken, ...)."""


def free_port() -> int:
    """A free TCP port on 127.0.0.1."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def write_credentials(folder: Path, identities: tuple[str, ...] = IDENTITIES) -> dict[str, Path]:
    """The installation's credentials, made as an operator makes them (runtime.credentials).

    Returns ``{"users": path, "ca": path, identity: NAME.credentials, ...}`` (each
    identity's ``NAME.pem`` and ``NAME.key`` beside its credentials); files are mode 0600.
    """
    return make_credentials(folder, identities)


def shipped_opens() -> dict[str, list[str]]:
    """``metadata.stairs.opens`` of the shipped secure-local.json5."""
    import zenoh

    config = zenoh.Config.from_file(str(SECURE_LOCAL))
    return {k: list(v) for k, v in json.loads(config.get_json("metadata"))["stairs"]["opens"]
            .items()}


def remap(endpoint: str, ports: dict[int, int]) -> str:
    """``endpoint`` with a shipped port replaced by this trial's."""
    match = re.fullmatch(r"(\w+/127\.0\.0\.1):(\d+)", endpoint)
    if match is None:
        raise TrialError(f"unexpected endpoint in {SECURE_LOCAL.name}: {endpoint}")
    return f"{match.group(1)}:{ports[int(match.group(2))]}"


@dataclass
class Daemon:
    """One daemon subprocess of the trial."""

    name: str
    proc: subprocess.Popen[bytes]
    log_path: Path

    def tail(self, lines: int = 8) -> str:
        """The last lines of its log."""
        try:
            return " | ".join(self.log_path.read_text(errors="replace").splitlines()[-lines:])
        except OSError:
            return ""


def wait_until(predicate: Callable[[], Any], timeout_s: float, what: str) -> Any:
    """Poll ``predicate`` until true; TrialError after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise TrialError(f"timed out after {timeout_s:.0f} s waiting for {what}")


class SecureStack:
    """Planner, gait and lockstep simulator on the secured config, stopped on exit."""

    def __init__(self, work: Path) -> None:
        self.work = work
        self.files = write_credentials(work / "credentials")
        self.ports = {name: free_port() for name in SHIPPED_PORTS}
        by_shipped = {SHIPPED_PORTS[name]: port for name, port in self.ports.items()}
        self.opens = {who: [remap(e, by_shipped) for e in endpoints]
                      for who, endpoints in shipped_opens().items()}
        self.daemons: list[Daemon] = []
        grid = load_scenario(SCENARIO).rasterise()
        self.map_path = work / "map.npz"
        save_map(self.map_path, grid)

    def endpoint(self, name: str) -> str:
        """The listen endpoint of daemon ``name`` in this trial."""
        return f"tcp/127.0.0.1:{self.ports[name]}"

    def bus_args(self, name: str) -> list[str]:
        """``--set`` arguments of daemon ``name``: the secured config and its identity."""
        connect = ", ".join(f'"{e}"' for e in self.opens[name])
        return ["--set", f'bus.zenoh_config="{SECURE_LOCAL}"',
                "--set", f'bus.credentials="{self.files[name]}"',
                "--set", f'bus.users="{self.files["users"]}"',
                "--set", f'bus.listen=["{self.endpoint(name)}"]',
                "--set", f"bus.connect=[{connect}]"]

    def start(self) -> None:
        """Start the three daemons (TrialError if one exits or is not up in time)."""
        python = [sys.executable, "-m", "runtime.cli"]
        commands = {
            "sim": [*python, "sim", "serve", "--config", str(ROOT / "config/sim.toml"),
                    "--scenario", str(SCENARIO), "--clock", "lockstep",
                    "--set", "camera.enabled=false", *self.bus_args("sim")],
            "gait": [*python, "daemon", "gait", "--config", str(ROOT / "config/gait.toml"),
                     *self.bus_args("gait")],
            "planner": [*python, "daemon", "planner", "--config",
                        str(ROOT / "config/planner.toml"), "--set", "map_source=file",
                        "--set", f'map_file="{self.map_path}"', *self.bus_args("planner")],
        }
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        env.pop("NOTIFY_SOCKET", None)
        env.pop("STAIRS_ZENOH_CREDENTIALS", None)
        for name, argv in commands.items():
            log_path = self.work / f"{name}.log"
            with open(log_path, "wb") as log_file:
                proc = subprocess.Popen(argv, stdout=log_file, stderr=subprocess.STDOUT,
                                        env=env, cwd=str(ROOT), start_new_session=True)
            self.daemons.append(Daemon(name, proc, log_path))

    def check_running(self) -> None:
        """TrialError naming a daemon that exited."""
        for daemon in self.daemons:
            code = daemon.proc.poll()
            if code is not None:
                raise TrialError(f"{daemon.name} exited with code {code}: {daemon.tail()}")

    def stop(self) -> None:
        """SIGTERM each daemon, SIGKILL what is left after 5 s."""
        for daemon in self.daemons:
            if daemon.proc.poll() is None:
                os.killpg(daemon.proc.pid, signal.SIGTERM)
        deadline = time.monotonic() + 5.0
        for daemon in self.daemons:
            try:
                daemon.proc.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                os.killpg(daemon.proc.pid, signal.SIGKILL)
                daemon.proc.wait(5.0)

    def client_session(self, credentials: str | None) -> Any:
        """A client session (as ``stairs goal`` opens one) to every daemon, with ``credentials``.

        With credentials (a certificate beside them) its links are TLS.
        """
        connect = tuple(self.endpoint(name) for name in SHIPPED_PORTS)
        return open_session(BusConfig(connect=connect, credentials=credentials or ""))

    def intruder_session(self, kind: str) -> Any:
        """The session of intruder ``kind`` (one of INTRUDERS), dialling every daemon."""
        folder = self.work / "intruders" / kind
        folder.mkdir(parents=True)
        if kind == "no-credentials":  # TLS, the CA trusted, but no certificate, no password
            config = zenoh_config(BusConfig(connect=tuple(
                self.endpoint(name).replace("tcp/", "tls/") for name in SHIPPED_PORTS)))
            config.insert_json5("transport/link/tls/root_ca_certificate",
                                json.dumps(str(self.files["ca"])))
            import zenoh

            return zenoh.open(config)
        real = self.work / "credentials"
        if kind == "wrong-password":  # the operator's certificate, a wrong password
            for name in ("operator.pem", "operator.key", "ca.pem"):
                shutil.copy(real / name, folder / name)
            (folder / "operator.credentials").write_text("operator:not-the-password\n")
            return self.client_session(str(folder / "operator.credentials"))
        if kind == "no-permission":  # the valid viz identity
            return self.client_session(str(self.files["viz"]))
        if kind == "foreign-certificate":  # "sim" certified by another CA, sim's real password
            make_credentials(folder, ("sim",))
            shutil.copy(self.files["sim"], folder / "sim.credentials")
            shutil.copy(self.files["ca"], folder / "ca.pem")  # it trusts the daemons
            return self.client_session(str(folder / "sim.credentials"))
        raise TrialError(f"no intruder {kind!r}")
