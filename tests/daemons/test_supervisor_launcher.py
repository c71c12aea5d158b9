"""runtime.launch: a failed start leaves no child behind; a reserved port is nobody else's."""

import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from runtime.launch import DaemonSpec, LaunchError, Stack, free_tcp_port

ROOT = Path(__file__).resolve().parents[2]
VIZ = ["daemon", "viz", "--config", str(ROOT / "config" / "viz.toml"), "--set", 'recording=""']


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    # Members may be zombies waiting for init: only live ones count.
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            fields = stat[stat.rfind(")") + 2:].split()
            if int(fields[2]) == pgid and fields[0] not in "ZX":
                return True
    return False


def test_a_start_failing_inside_with_stops_the_children_already_started(tmp_path):
    # The planner's configuration is bad (exit 2 at once); the viz bridge is fine and slower.
    stack = Stack([DaemonSpec("viz", VIZ),
                   DaemonSpec("planner", ["daemon", "planner", "--set", "no_such_key=1"])],
                  tmp_path / "logs")
    with pytest.raises(LaunchError) as failure:
        with stack:
            pytest.fail("the stack must not start")
    assert failure.value.name == "planner"
    assert "no_such_key" in failure.value.log_tail
    viz = stack.children["viz"].proc
    assert viz.returncode is not None, "the viz daemon was left running"
    assert not _group_alive(viz.pid), "something of the viz daemon's was left running"
    stack.stop()  # a second stop does nothing


def test_free_ports_are_below_the_ephemeral_range_and_never_handed_out_twice():
    low = int(Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()[0])
    # Another process reserves ports while this one does: no port is given to both.
    other = subprocess.Popen(
        [sys.executable, "-c", "import sys\nfrom runtime.launch import free_tcp_port\n"
         "print(' '.join(str(free_tcp_port()) for _ in range(300)), flush=True)\n"
         "sys.stdin.read()\n"],
        cwd=ROOT, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        mine = {free_tcp_port() for _ in range(300)}
        assert other.stdout is not None
        theirs = {int(p) for p in other.stdout.readline().split()}
    finally:
        other.communicate(timeout=30)  # closes its stdin: it exits, dropping its reservations
    assert len(mine) == 300 and len(theirs) == 300
    assert not mine & theirs
    assert max(mine | theirs) < low


def test_a_port_taken_before_the_child_binds_it_starts_the_stack_on_a_new_one(tmp_path):
    spec = DaemonSpec("viz", VIZ)
    taken = spec.port
    squatter = socket.socket()
    squatter.bind(("127.0.0.1", taken))  # another program, not a launcher, takes it first
    squatter.listen()
    try:
        with Stack([spec], tmp_path / "logs") as stack:
            assert spec.port != taken
            stack.check_alive()
            with socket.create_connection(("127.0.0.1", spec.port), timeout=5):
                pass  # the daemon listens on its new port
    finally:
        squatter.close()
