"""Each key only from the identity that publishes it, whichever end opened the link.

Five in-process Zenoh sessions on the shipped ``config/zenoh/secure-local.json5``
(loopback ports of their own), each with its own certificate and password made
by ``runtime.credentials``: the simulator listens; the gait listens and dials the
simulator (the robot's state comes over the link the gait opened, where a user
name rule could name no one); the planner, the viz and an operator client dial
both. What arrives is counted where it arrives. Bad credentials set-ups are a
one-line error.
"""

from __future__ import annotations

import collections
import json
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import zenoh

from protocol import Keys
from runtime.access import CredentialsError, tls_endpoint
from runtime.credentials import make_credentials
from runtime.service import BusConfig, zenoh_config
from tests.reliability.harness import free_port, wait_until

ROOT = Path(__file__).resolve().parents[2]
SECURE_LOCAL = ROOT / "config" / "zenoh" / "secure-local.json5"
KEYS = Keys("nao")
N = 100  # messages each sender puts on each key
LINK_S = 10.0  # [s] links open and declarations propagate well within this (bounded wait)

pytestmark = pytest.mark.skipif(shutil.which("openssl") is None,
                                reason="the openssl command line tool is not installed")


class Inbox:
    """Counts what arrives, per key and payload (the payload names its sender)."""

    def __init__(self) -> None:
        self.counts: collections.Counter[tuple[str, bytes]] = collections.Counter()
        self.lock = threading.Lock()

    def __call__(self, sample: Any) -> None:
        with self.lock:
            self.counts[(str(sample.key_expr), sample.payload.to_bytes())] += 1

    def of(self, key: str, sender: str) -> int:
        with self.lock:
            return self.counts[(key, sender.encode())]


@pytest.fixture(scope="module")
def stack(tmp_path_factory) -> Iterator[dict[str, Any]]:
    folder = tmp_path_factory.mktemp("identities")
    files = make_credentials(folder)
    port = {"sim": free_port(), "gait": free_port()}
    dials = {"sim": [], "gait": ["sim"], "planner": ["sim", "gait"], "viz": ["sim", "gait"],
             "operator": ["sim", "gait"]}
    sessions: dict[str, Any] = {}
    try:
        for name, targets in dials.items():  # the listeners first
            bus = BusConfig(zenoh_config=str(SECURE_LOCAL), credentials=str(files[name]),
                            users=str(files["users"]), shared_memory=False,
                            listen=(f"tcp/127.0.0.1:{port[name]}",) if name in port else (),
                            connect=tuple(f"tcp/127.0.0.1:{port[t]}" for t in targets))
            config = zenoh_config(bus)
            if name not in port:
                config.insert_json5("listen/endpoints", "[]")  # a dialler only
            sessions[name] = zenoh.open(config)
        inbox = {name: Inbox() for name in ("sim", "gait")}
        for name, box in inbox.items():
            sessions[name].declare_subscriber(KEYS.all, box)
        # each dialler has both listeners as peers
        wait_until(lambda: all(len(list(sessions[n].info.peers_zid())) >= len(t)
                               for n, t in dials.items()), LINK_S, "the links")
        yield {"sessions": sessions, "inbox": inbox, "files": files}
    finally:
        for session in sessions.values():
            session.close()


def flood(stack: dict[str, Any], key: str, senders: tuple[str, ...]) -> None:
    """N puts on ``key`` from each sender (payload: the sender's name), then a settle."""
    publishers = {s: stack["sessions"][s].declare_publisher(key) for s in senders}
    time.sleep(0.3)  # the publishers' declarations reach the peers' matching
    for _ in range(N):
        for sender, publisher in publishers.items():
            publisher.put(sender.encode())
        time.sleep(0.001)
    time.sleep(0.5)
    for publisher in publishers.values():
        publisher.undeclare()


def test_the_robot_state_reaches_the_gait_only_from_the_simulator(stack):
    # the gait opened the link to the simulator: only a certificate names the simulator
    flood(stack, KEYS.robot_state, ("sim", "planner", "viz", "operator"))
    gait = stack["inbox"]["gait"]
    assert gait.of(KEYS.robot_state, "sim") == N
    for intruder in ("planner", "viz", "operator"):
        assert gait.of(KEYS.robot_state, intruder) == 0, intruder


def test_joint_commands_reach_the_simulator_only_from_the_gait(stack):
    flood(stack, KEYS.joint_command, ("gait", "planner", "viz", "operator"))
    sim = stack["inbox"]["sim"]
    assert sim.of(KEYS.joint_command, "gait") == N
    for intruder in ("planner", "viz", "operator"):
        assert sim.of(KEYS.joint_command, intruder) == 0, intruder


def test_plans_and_cancels_reach_the_gait_only_from_their_identities(stack):
    flood(stack, KEYS.plan, ("planner", "sim", "viz", "operator"))
    flood(stack, KEYS.cancel, ("operator", "planner", "sim", "viz"))
    gait = stack["inbox"]["gait"]
    assert gait.of(KEYS.plan, "planner") == N
    # a client cancels, and so does the planner (its stop before a blocked step)
    assert gait.of(KEYS.cancel, "operator") == gait.of(KEYS.cancel, "planner") == N
    assert sum(gait.of(KEYS.plan, s) for s in ("sim", "viz", "operator")) == 0
    assert sum(gait.of(KEYS.cancel, s) for s in ("sim", "viz")) == 0


def test_a_heartbeat_is_heard_only_from_the_daemon_it_names(stack):
    key = KEYS.heartbeat("gait")
    flood(stack, key, ("gait", "planner", "viz"))
    sim = stack["inbox"]["sim"]
    assert sim.of(key, "gait") == N
    assert sim.of(key, "planner") == sim.of(key, "viz") == 0


def test_the_gait_sees_the_planners_token_come_and_go_and_no_forged_one(stack):
    sessions = stack["sessions"]
    events: list[tuple[str, str]] = []
    lock = threading.Lock()

    def on_token(sample: Any) -> None:
        with lock:
            events.append((str(sample.kind), str(sample.key_expr)))

    key = KEYS.liveliness("planner")
    subscriber = sessions["gait"].liveliness().declare_subscriber(key, on_token, history=True)
    try:
        forged = sessions["viz"].liveliness().declare_token(key)  # the viz posing as planner
        time.sleep(1.0)
        assert not events, "a token from the viz identity arrived"
        token = sessions["planner"].liveliness().declare_token(key)
        wait_until(lambda: any("PUT" in kind for kind, _ in events), LINK_S,
                   "the planner's token at the gait")
        token.undeclare()  # as when the planner stops: the gait must hear it go
        wait_until(lambda: any("DELETE" in kind for kind, _ in events), LINK_S,
                   "the planner's token gone at the gait")
        forged.undeclare()
    finally:
        subscriber.undeclare()


# --- set-ups that cannot work: a one-line error, nothing opened -----------------------


def test_a_secured_daemon_without_its_certificate_is_a_one_line_error(tmp_path, stack):
    lonely = tmp_path / "gait.credentials"  # a password, no certificate beside it
    shutil.copy(stack["files"]["gait"], lonely)
    bus = BusConfig(zenoh_config=str(SECURE_LOCAL), credentials=str(lonely),
                    users=str(stack["files"]["users"]))
    with pytest.raises(CredentialsError, match="mutual TLS") as info:
        zenoh_config(bus)
    assert "\n" not in str(info.value)
    (tmp_path / "gait.pem").write_text("x")  # a certificate without its key
    with pytest.raises(CredentialsError, match=r"gait\.key"):
        zenoh_config(bus)
    with pytest.raises(CredentialsError, match="name this daemon's credentials"):
        zenoh_config(BusConfig(zenoh_config=str(SECURE_LOCAL)))


def test_a_tls_identity_links_over_tls_only(stack):
    assert tls_endpoint("tcp/127.0.0.1:7448") == "tls/127.0.0.1:7448"
    assert tls_endpoint("tls/192.0.2.20:7449") == "tls/192.0.2.20:7449"
    with pytest.raises(CredentialsError, match="tls/"):
        tls_endpoint("unixsock-stream//tmp/gait.sock")
    config = zenoh_config(BusConfig(credentials=str(stack["files"]["operator"]),
                                    connect=("tcp/127.0.0.1:7447",)))
    assert json.loads(config.get_json("connect/endpoints")) == ["tls/127.0.0.1:7447"]
    listen = json.loads(config.get_json("listen/endpoints"))  # Zenoh's default, per mode
    assert all(e.startswith("tls/") for endpoints in listen.values() for e in endpoints)


def test_the_daemon_command_line_refuses_a_secured_config_without_credentials():
    result = subprocess.run(
        [sys.executable, "-m", "runtime.cli", "daemon", "gait", "--config",
         str(ROOT / "config" / "gait.toml"), "--set", f'bus.zenoh_config="{SECURE_LOCAL}"',
         "--set", f'bus.listen=["tcp/127.0.0.1:{free_port()}"]'],
        capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert result.returncode == 2, result.stderr
    errors = [line for line in result.stderr.splitlines() if "ERROR" in line]
    assert len(errors) == 1 and "bus.credentials" in errors[0] and "mutual TLS" in errors[0]
    assert "Traceback" not in result.stderr


# --- the credentials tool --------------------------------------------------------------


def test_the_credentials_tool_adds_identities_and_never_overwrites(tmp_path):
    folder = tmp_path / "zenoh"
    tool = [sys.executable, "-m", "runtime.credentials", str(folder)]
    made = subprocess.run([*tool, "--identity", "gait", "--identity", "sim"],
                          capture_output=True, text=True, timeout=60)
    assert made.returncode == 0, made.stderr
    assert {p.name for p in folder.iterdir()} == {
        "ca.pem", "ca.key", "users", "gait.credentials", "gait.pem", "gait.key",
        "sim.credentials", "sim.pem", "sim.key"}
    assert all(p.stat().st_mode & 0o077 == 0 for p in folder.iterdir())  # owner only
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    again = subprocess.run([*tool, "--identity", "planner", "--identity", "gait"],
                           capture_output=True, text=True, timeout=60)
    assert again.returncode == 2
    assert again.stderr.strip().count("\n") == 0 and "'gait' exists already" in again.stderr
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before  # nothing changed
    added = subprocess.run([*tool, "--identity", "operator"], capture_output=True, text=True,
                           timeout=60)
    assert added.returncode == 0, added.stderr
    assert (folder / "ca.pem").read_bytes() == before["ca.pem"]  # the same CA
    users = (folder / "users").read_text().splitlines()
    assert [line.split(":")[0] for line in users] == ["gait", "sim", "operator"]
    issuer = subprocess.run(["openssl", "verify", "-CAfile", str(folder / "ca.pem"),
                             str(folder / "operator.pem")], capture_output=True, text=True,
                            timeout=30)
    assert issuer.returncode == 0, issuer.stderr
    subject = subprocess.run(["openssl", "x509", "-noout", "-subject", "-in",
                              str(folder / "operator.pem")], capture_output=True, text=True,
                             timeout=30)
    assert "CN = operator" in subject.stdout or "CN=operator" in subject.stdout
