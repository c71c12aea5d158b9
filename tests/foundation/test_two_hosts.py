"""The shipped two-host Zenoh configs work across a real (virtual) network.

The test builds the thesis' set-up, a PC and a robot on one Ethernet cable,
out of two network namespaces joined by a veth pair carrying 192.0.2.10/24
(PC) and 192.0.2.20/24 (robot), exactly the addresses written in
``config/zenoh/pc.json5`` and ``config/zenoh/robot.json5``. Each side is a real
process (``tests/foundation/two_hosts_peer.py``) started with ``ip netns exec``
that opens its session from the shipped config. Nothing touches the host's own
interfaces or routes: the veth is created directly inside the namespaces and
disappears with them.

Needs root and iproute2 (``ip``, ``ss``); skips with the reason otherwise.
"""

from __future__ import annotations

import json
import os
import queue
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import zenoh

from protocol import Goal, GoalReply, Heartbeat, Keys, RobotState, decode
from tests.environment import missing
from tests.foundation.two_hosts_peer import GOAL, SENDERS, robot_state

ROOT = Path(__file__).resolve().parents[2]
PEER_SCRIPT = Path(__file__).with_name("two_hosts_peer.py")
ADDRESSES = {"pc": "192.0.2.10", "robot": "192.0.2.20"}  # as in config/zenoh/*.json5
PREFIX_LEN = 24
CONNECT_TIMEOUT_S = 10.0  # [s] both sides up, connected, first messages through
MARGIN_S = 2.0  # [s] beyond the lease: keep-alive period, scheduling on 2 busy cores
KEYS = Keys("nao")


def _lease_s(side: str) -> float:
    """The lease [s] configured in the shipped config of ``side``."""
    config = zenoh.Config.from_file(str(ROOT / "config" / "zenoh" / f"{side}.json5"))
    return float(json.loads(config.get_json("transport/link/tx/lease"))) / 1000.0


def _ip(*args: str) -> None:
    """Run one ``ip`` command; CalledProcessError (with stderr) when it fails."""
    subprocess.run(["ip", *args], check=True, capture_output=True, text=True, timeout=10)


@pytest.fixture(scope="module")
def namespaces() -> Iterator[dict[str, str]]:
    """Two namespaces ``{"pc": name, "robot": name}`` joined by a veth pair, links up."""
    if shutil.which("ip") is None or shutil.which("ss") is None:
        missing("iproute2 (ip, ss): apt-get install iproute2")
    names = {side: f"stairs-{side}-{os.getpid()}" for side in ("pc", "robot")}
    try:
        _ip("netns", "add", names["pc"])
    except subprocess.CalledProcessError as exc:
        missing(f"root, to create a network namespace ({exc.stderr.strip()})")
    created = [names["pc"]]
    try:
        _ip("netns", "add", names["robot"])
        created.append(names["robot"])
        # Both ends are born inside the namespaces: the host's link table never sees them.
        _ip("link", "add", "eth-pc", "netns", names["pc"], "type", "veth",
            "peer", "name", "eth-robot", "netns", names["robot"])
        for side, ns in names.items():
            _ip("-n", ns, "addr", "add", f"{ADDRESSES[side]}/{PREFIX_LEN}", "dev", f"eth-{side}")
            _ip("-n", ns, "link", "set", "lo", "up")
            _ip("-n", ns, "link", "set", f"eth-{side}", "up")
        yield names
    finally:
        for ns in created:  # deleting a namespace deletes its end of the veth too
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=10)


@dataclass
class Peer:
    """One side's process and the events it printed, each with its arrival time."""

    side: str
    process: subprocess.Popen[str]
    stderr: Any
    events: queue.Queue[tuple[float, dict[str, Any]]] = field(default_factory=queue.Queue)
    seen: list[dict[str, Any]] = field(default_factory=list)

    def read(self) -> None:
        """Reader thread: one JSON object a line, stamped on arrival [monotonic s]."""
        assert self.process.stdout is not None
        for line in self.process.stdout:
            try:
                event = json.loads(line)
            except json.JSONDecodeError:
                event = {"event": "garbage", "line": line}
            self.events.put((time.monotonic(), event))

    def wait_for(self, predicate: Callable[[dict[str, Any]], bool], timeout_s: float,
                 what: str) -> tuple[float, dict[str, Any]]:
        """The first event (seen before or arriving within ``timeout_s``) matching ``predicate``."""
        for event in self.seen:
            if predicate(event):
                return event["_t"], event
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            try:
                t, event = self.events.get(timeout=left)
            except queue.Empty:
                break
            event["_t"] = t
            self.seen.append(event)
            if predicate(event):
                return t, event
        raise AssertionError(f"{self.side}: no {what} within {timeout_s:.1f} s; "
                             f"events {[e['event'] for e in self.seen]}; "
                             f"exit {self.process.poll()}; stderr: {self.stderr_text()[-2000:]}")

    def message(self, event: str, timeout_s: float = CONNECT_TIMEOUT_S) -> Any:
        """Decode the wire bytes of the first ``event`` the peer received."""
        _, found = self.wait_for(lambda e: e["event"] == event, timeout_s, event)
        return decode(bytes.fromhex(found["hex"]))

    def stderr_text(self) -> str:
        """What the process wrote to stderr so far."""
        self.stderr.flush()
        self.stderr.seek(0)
        return str(self.stderr.read())

    def stop(self) -> None:
        """Kill the process (also when frozen) and reap it."""
        if self.process.poll() is None:
            self.process.kill()
            self.process.send_signal(signal.SIGCONT)
        try:
            self.process.wait(timeout=5)
        finally:
            if self.process.stdout is not None:
                self.process.stdout.close()
            self.stderr.close()


@pytest.fixture
def peers(namespaces: dict[str, str]) -> Iterator[dict[str, Peer]]:
    """Both sides running, each in its namespace, on the shipped configs."""
    started: dict[str, Peer] = {}
    try:
        for side in ("pc", "robot"):
            stderr = tempfile.TemporaryFile("w+")
            process = subprocess.Popen(
                ["ip", "netns", "exec", namespaces[side], sys.executable, str(PEER_SCRIPT), side],
                cwd=ROOT, stdout=subprocess.PIPE, stderr=stderr, text=True,
                env={**os.environ, "PYTHONUNBUFFERED": "1"})
            peer = Peer(side, process, stderr)
            started[side] = peer
            threading.Thread(target=peer.read, daemon=True).start()
        yield started
    finally:
        for peer in started.values():
            peer.stop()


def _is_alive(sender: str) -> Callable[[dict[str, Any]], bool]:
    key = KEYS.liveliness(sender)
    return lambda e: e["event"] == "alive" and e["key"] == key


def _is_gone(sender: str) -> Callable[[dict[str, Any]], bool]:
    key = KEYS.liveliness(sender)
    return lambda e: e["event"] == "gone" and e["key"] == key


def _connected(peers: dict[str, Peer]) -> None:
    """Wait until each side sees the other's liveliness token."""
    peers["pc"].wait_for(_is_alive(SENDERS["robot"]), CONNECT_TIMEOUT_S, "robot token")
    peers["robot"].wait_for(_is_alive(SENDERS["pc"]), CONNECT_TIMEOUT_S, "pc token")


def test_protocol_messages_cross_the_cable_both_ways(namespaces, peers):
    # Robot -> PC: a Goal query (the planner runs on the PC) and 100 Hz RobotState.
    goal = peers["pc"].message("goal")
    assert isinstance(goal, Goal) and goal == GOAL
    state = peers["pc"].message("robot_state")
    assert isinstance(state, RobotState)
    assert state == robot_state(state.tick), "RobotState arrived altered"
    # PC -> robot: the GoalReply to that query and the planner's heartbeat.
    reply = peers["robot"].message("goal_reply")
    assert isinstance(reply, GoalReply)
    assert reply.accepted and reply.goal_id == GOAL.goal_id
    assert reply.plan_id == f"plan-{GOAL.goal_id}" and reply.steps == 7
    beat = peers["robot"].message("heartbeat")
    assert isinstance(beat, Heartbeat) and beat.sender == SENDERS["pc"]
    _connected(peers)
    # And it went over the cable between the configured endpoints, not anything else.
    sockets = subprocess.run(
        ["ip", "netns", "exec", namespaces["pc"], "ss", "-Htn", "state", "established"],
        check=True, capture_output=True, text=True, timeout=10).stdout
    endpoints = {f"{ADDRESSES['pc']}:7447", f"{ADDRESSES['robot']}:7448"}
    links = [line for line in sockets.splitlines()
             if ADDRESSES["robot"] in line and any(ep in line for ep in endpoints)]
    assert links, f"no TCP link PC <-> robot on the configured endpoints:\n{sockets}"


def test_frozen_robot_is_noticed_by_the_pc_within_the_lease(peers):
    # A hung robot keeps its TCP socket open: only the lease can tell the PC.
    _connected(peers)
    peers["robot"].process.send_signal(signal.SIGSTOP)
    frozen_at = time.monotonic()
    bound_s = _lease_s("robot") + MARGIN_S
    gone_at, _ = peers["pc"].wait_for(_is_gone(SENDERS["robot"]), bound_s, "robot token DELETE")
    assert gone_at - frozen_at <= bound_s


def test_killed_pc_is_noticed_by_the_robot(peers):
    _connected(peers)
    peers["pc"].process.kill()
    bound_s = _lease_s("pc") + MARGIN_S
    peers["robot"].wait_for(_is_gone(SENDERS["pc"]), bound_s, "pc token DELETE")
