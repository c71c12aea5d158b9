"""A daemon under SCHED_FIFO when its unit asks (``$STAIRS_RT_PRIORITY``), as on a robot.

The fixture daemon of tests/foundation runs as a child process; its threads
(Zenoh's included, started after the policy is set) are read from /proc.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from protocol.errors import ConfigError
from runtime.service import RT_PRIORITY_ENV, realtime_priority

ROOT = Path(__file__).resolve().parents[2]
FIXTURE = ROOT / "tests" / "foundation" / "daemon_fixture.py"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start(priority: str) -> subprocess.Popen[str]:
    env = dict(os.environ, PYTHONUNBUFFERED="1", PYTHONPATH=str(ROOT))
    env[RT_PRIORITY_ENV] = priority
    env.pop("NOTIFY_SOCKET", None)
    return subprocess.Popen([sys.executable, str(FIXTURE), str(free_port()), "ok"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_the_priority_is_read_from_the_environment():
    assert realtime_priority({}) == 0
    assert realtime_priority({RT_PRIORITY_ENV: " 50 "}) == 50
    for bad in ("0", "100", "high", "1.5"):
        with pytest.raises(ConfigError, match="from 1 to 99"):
            realtime_priority({RT_PRIORITY_ENV: bad})


def test_a_bad_priority_is_a_one_line_error_and_exit_2():
    proc = start("high")
    _out, err = proc.communicate(timeout=30)
    assert proc.returncode == 2
    errors = [line for line in err.splitlines() if "ERROR" in line]
    assert len(errors) == 1 and RT_PRIORITY_ENV in errors[0] and "Traceback" not in err


def test_the_daemons_threads_run_under_sched_fifo():
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (OSError, AttributeError):
        pytest.skip("no permission to use SCHED_FIFO here")
    proc = start("20")
    try:
        deadline = time.monotonic() + 30
        policies: dict[int, int] = {}
        while time.monotonic() < deadline:
            tids = [int(t) for t in os.listdir(f"/proc/{proc.pid}/task")]
            policies = {}
            for tid in tids:
                try:
                    policies[tid] = os.sched_getscheduler(tid)
                except OSError:  # the thread ended meanwhile
                    continue
            if len(policies) >= 4:  # the session is open: Zenoh's threads run
                break
            time.sleep(0.2)
        assert os.sched_getscheduler(proc.pid) == os.SCHED_FIFO
        assert os.sched_getparam(proc.pid).sched_priority == 20
        fifo = [tid for tid, policy in policies.items() if policy == os.SCHED_FIFO]
        assert len(fifo) >= 3, policies  # the main thread and Zenoh's runtime threads
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.communicate(timeout=20)
    assert proc.returncode == 0


def _slice_ns(pid: int, tid: int) -> int | None:
    try:
        text = Path(f"/proc/{pid}/task/{tid}/sched").read_text()
    except OSError:  # the thread ended meanwhile
        return None
    for line in text.splitlines():
        if line.startswith("se.slice"):
            return int(line.split(":")[1])
    return None


def test_a_daemon_asks_for_the_slice_its_unit_names_without_privileges():
    # $STAIRS_SCHED_SLICE_US (the gait's and simulator's units): the main thread and the
    # threads started after it (Zenoh's) run with that slice; no privilege is needed.
    from runtime.supervisor.scheduling import SLICE_ENV, slice_request_us

    assert slice_request_us({}) == 0 and slice_request_us({SLICE_ENV: "300"}) == 300
    env = dict(os.environ, PYTHONUNBUFFERED="1", PYTHONPATH=str(ROOT), **{SLICE_ENV: "300"})
    env.pop("NOTIFY_SOCKET", None)
    env.pop(RT_PRIORITY_ENV, None)
    drop = ["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups"] if (
        os.geteuid() == 0 and Path("/usr/bin/setpriv").exists()) else []
    proc = subprocess.Popen([*drop, sys.executable, str(FIXTURE), str(free_port()), "ok"],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=ROOT)
    try:
        deadline = time.monotonic() + 30
        slices: dict[int, int | None] = {}
        while time.monotonic() < deadline:
            slices = {int(t): _slice_ns(proc.pid, int(t))
                      for t in os.listdir(f"/proc/{proc.pid}/task")}
            if sum(s == 300_000 for s in slices.values()) >= 3:
                break
            time.sleep(0.2)
        if not Path(f"/proc/{proc.pid}/sched").read_text().count("se.slice"):
            pytest.skip("this kernel shows no se.slice")
        assert _slice_ns(proc.pid, proc.pid) == 300_000, slices
        assert sum(s == 300_000 for s in slices.values()) >= 3, slices  # Zenoh's threads too
    finally:
        proc.send_signal(signal.SIGTERM)
        _out, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    assert "scheduler slice 300 us" in err


def test_a_bad_slice_is_a_one_line_error_and_exit_2():
    from runtime.supervisor.scheduling import SLICE_ENV

    env = dict(os.environ, PYTHONUNBUFFERED="1", PYTHONPATH=str(ROOT), **{SLICE_ENV: "5"})
    env.pop("NOTIFY_SOCKET", None)
    env.pop(RT_PRIORITY_ENV, None)
    proc = subprocess.Popen([sys.executable, str(FIXTURE), str(free_port()), "ok"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _out, err = proc.communicate(timeout=30)
    assert proc.returncode == 2
    errors = [line for line in err.splitlines() if "ERROR" in line]
    assert len(errors) == 1 and SLICE_ENV in errors[0] and "Traceback" not in err
