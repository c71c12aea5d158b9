"""The supervisor on small services: READY, watchdog, restart, start limit, stop (seconds each).

The services are short Python programs that speak sd_notify through the
daemons' own notifier (runtime.service.SdNotifier); the supervisor is the one
`stairs up` starts, driven through the CLI as an operator would.
"""

import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
STAIRS = [sys.executable, "-m", "runtime.cli"]
PY = sys.executable


def stairs(*args: str, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*STAIRS, *args], capture_output=True, text=True, timeout=timeout,
                          cwd=ROOT)


def state_of(state_dir: Path) -> dict[str, dict]:
    result = stairs("ps", "--json", "--state-dir", str(state_dir))
    assert result.returncode == 0, result.stdout + result.stderr
    return {u["name"]: u for u in json.loads(result.stdout)["units"]}


def polled(state_dir: Path) -> dict[str, dict]:
    """The supervisor's state file as `stairs ps --json` prints it (cheap enough to poll)."""
    try:
        return {u["name"]: u for u in json.loads((state_dir / "state.json").read_text())["units"]}
    except (OSError, ValueError):
        return {}


def wait_for(predicate, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.1)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def write_units(folder: Path, target: str, units: dict[str, str],
                scripts: dict[str, str]) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for name, body in scripts.items():
        (folder / name).write_text(textwrap.dedent(body))
    for name, body in units.items():
        (folder / name).write_text(textwrap.dedent(body).replace("@DIR@", str(folder))
                                   .replace("@PY@", PY).replace("@ROOT@", str(ROOT)))
    (folder / target).write_text(f"[Unit]\nWants={' '.join(units)}\n")


@pytest.fixture
def supervised(tmp_path):
    """(units folder, state folder); whatever was brought up is brought down at the end."""
    units, state = tmp_path / "units", tmp_path / "state"
    yield units, state
    stairs("down", "--state-dir", str(state), "--timeout", "10", timeout=30)


HANGS = """\
    import os, sys, time
    from runtime.service import SdNotifier
    with open(sys.argv[1], "a") as f:
        f.write(f"{os.getpid()}\\n")
    notifier = SdNotifier()
    notifier.ready("up")
    for _ in range(2):          # the loop makes progress for a while...
        time.sleep(0.3)
        notifier.watchdog()
    time.sleep(60)              # ...then hangs: no more WATCHDOG=1
"""


def test_a_hung_service_is_killed_by_the_watchdog_and_restarted(supervised):
    units, state = supervised
    write_units(units, "demo.target", {"hangs.service": """\
        [Service]
        Type=notify
        WorkingDirectory=@ROOT@
        ExecStart=@PY@ @DIR@/hangs.py @DIR@/pids
        WatchdogSec=1s
        Restart=on-failure
        RestartSec=200ms
        """}, {"hangs.py": HANGS})
    up = stairs("up", "--units", str(units), "--target", "demo.target", "--state-dir", str(state))
    assert up.returncode == 0, up.stdout + up.stderr
    assert "hangs.service" in up.stdout and "ready in" in up.stdout
    # READY at t=0, pings until 0.6 s, the watchdog fires at 1.6 s, the restart comes 0.2 s later.
    unit = wait_for(lambda: (u := polled(state).get("hangs.service", {"restarts": 0}))["restarts"] >= 1
                    and u["active"] == "active" and u, 10, "a restart after the watchdog")
    pids = (units / "pids").read_text().split()
    assert len(pids) >= 2 and unit["pid"] == int(pids[-1])
    log = stairs("logs", "hangs", "--state-dir", str(state), "-n", "0").stdout
    assert "watchdog timeout (limit 1s): SIGABRT" in log
    assert "exited, signal=ABRT (result watchdog)" in log
    assert "Restart=on-failure: restarting in 0.2 s" in log


def test_no_ready_in_time_and_too_many_restarts_end_failed(supervised):
    units, state = supervised
    write_units(units, "demo.target", {
        "silent.service": """\
            [Service]
            Type=notify
            ExecStart=/bin/sleep 30
            TimeoutStartSec=500ms
            """,
        "crashes.service": """\
            [Unit]
            StartLimitIntervalSec=10s
            StartLimitBurst=3
            [Service]
            ExecStart=/bin/false
            Restart=on-failure
            RestartSec=100ms
            """}, {})
    up = stairs("up", "--units", str(units), "--target", "demo.target", "--state-dir", str(state))
    assert up.returncode == 1, "a unit that fails makes `stairs up` fail"
    assert "failed" in up.stderr
    units_now = wait_for(lambda: (s := polled(state)) and all(
        u["active"] == "failed" for u in s.values()) and s, 10, "both units to end failed")
    assert units_now["silent.service"]["result"] == "timeout"
    assert units_now["silent.service"]["last_exit"] == "signal=TERM"
    assert units_now["crashes.service"]["result"] == "start-limit-hit"
    assert units_now["crashes.service"]["starts"] == 3
    ps = stairs("ps", "--state-dir", str(state))
    assert "failed (failed) start-limit-hit" in ps.stdout


def test_ready_counts_only_from_the_main_process_unless_notify_access_all(supervised):
    units, state = supervised
    helper = """\
        import subprocess, sys, time
        # The main process stays silent; a process it starts sends READY=1.
        subprocess.Popen([sys.executable, "-c",
                          "from runtime.service import SdNotifier; SdNotifier().ready()"])
        time.sleep(30)
    """
    unit = """\
        [Service]
        Type=notify
        NotifyAccess={access}
        WorkingDirectory=@ROOT@
        ExecStart=@PY@ @DIR@/helper.py
        TimeoutStartSec=3s
        """
    write_units(units, "demo.target", {"main.service": unit.format(access="main"),
                                       "all.service": unit.format(access="all")},
                {"helper.py": helper})
    stairs("up", "--units", str(units), "--target", "demo.target", "--state-dir", str(state),
           "--no-block")
    final = wait_for(lambda: (s := polled(state)) and s.get("main.service", {}).get("active")
                     == "failed" and s, 15, "the main-only unit to time out")
    assert final["main.service"]["result"] == "timeout"
    assert final["all.service"]["active"] == "active"


def test_up_twice_starts_once_and_down_stops_the_whole_group_in_time(supervised):
    units, state = supervised
    spawner = """\
        import subprocess, sys, time
        from runtime.service import SdNotifier
        # A worker in the service's process group, as the sim's render worker is.
        worker = subprocess.Popen(["/bin/sleep", "60"])
        with open(sys.argv[1], "w") as f:
            f.write(str(worker.pid))
        SdNotifier().ready()
        time.sleep(60)
    """
    write_units(units, "demo.target", {"spawner.service": """\
        [Service]
        Type=notify
        WorkingDirectory=@ROOT@
        ExecStart=@PY@ @DIR@/spawner.py @DIR@/worker.pid
        TimeoutStopSec=2s
        """}, {"spawner.py": spawner})
    args = ["--units", str(units), "--target", "demo.target", "--state-dir", str(state)]
    first = stairs("up", *args)
    assert first.returncode == 0, first.stdout + first.stderr
    pid = state_of(state)["spawner.service"]["pid"]
    again = stairs("up", *args)
    assert again.returncode == 0 and "already up" in again.stdout and "nothing started" in again.stdout
    assert state_of(state)["spawner.service"]["pid"] == pid
    worker = int((units / "worker.pid").read_text())
    started = time.monotonic()
    down = stairs("down", "--state-dir", str(state))
    took = time.monotonic() - started
    assert down.returncode == 0 and "stack down in" in down.stdout, down.stdout + down.stderr
    assert took < 2 + 3 + 3, f"stairs down took {took:.1f} s"  # TimeoutStopSec + margin + start-up
    for gone in (pid, worker):
        assert not Path(f"/proc/{gone}").exists() or \
            Path(f"/proc/{gone}/stat").read_text().split(") ")[1][0] == "Z", f"{gone} survived"
    ps = stairs("ps", "--state-dir", str(state))
    assert ps.returncode == 3 and "stack is down" in ps.stdout
    assert stairs("down", "--state-dir", str(state)).stdout.strip() == "stack is already down"


def test_bad_units_and_names_are_one_line_errors_and_start_nothing(tmp_path):
    units, state = tmp_path / "units", tmp_path / "state"
    write_units(units, "demo.target", {"bad.service": "[Service]\nType=forking\n"
                                                      "ExecStart=/bin/true\n"}, {})
    up = stairs("up", "--units", str(units), "--target", "demo.target", "--state-dir", str(state))
    assert up.returncode == 2
    assert len(up.stderr.strip().splitlines()) == 1 and "Type=forking" in up.stderr
    assert not state.exists(), "nothing may be started or written"
    missing = stairs("up", "--target", "nosuch.target", "--state-dir", str(state))
    assert missing.returncode == 2 and "no unit nosuch.target" in missing.stderr
    logs = stairs("logs", "nosuch", "--state-dir", str(state))
    assert logs.returncode == 2 and "units: planner, gait, sim, viz" in logs.stderr
    assert len(logs.stderr.strip().splitlines()) == 1
    assert not os.path.exists(state)


def test_malformed_notifications_are_dropped_and_the_supervisor_goes_on(supervised):
    units, state = supervised
    noisy = """\
        import os, socket, time
        address = "\\0" + os.environ["NOTIFY_SOCKET"][1:]
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        for junk in (b"\\xff\\xfe\\x00garbage", b"no equals sign", b"READY=0",
                     b"WATCHDOG_USEC=soon\\nEXTEND_TIMEOUT_USEC=-5", b"=x", b"X" * 9000):
            sock.sendto(junk, address)
        time.sleep(0.3)
        sock.sendto(b"STATUS=fine after junk\\nREADY=1", address)
        time.sleep(30)
    """
    write_units(units, "demo.target", {"noisy.service": """\
        [Service]
        Type=notify
        WorkingDirectory=@ROOT@
        ExecStart=@PY@ @DIR@/noisy.py
        TimeoutStartSec=10s
        """}, {"noisy.py": noisy})
    up = stairs("up", "--units", str(units), "--target", "demo.target", "--state-dir", str(state))
    assert up.returncode == 0, up.stdout + up.stderr
    unit = state_of(state)["noisy.service"]
    assert unit["active"] == "active" and unit["status"] == "fine after junk"


def test_what_a_killed_supervisor_left_is_shown_and_stopped(supervised):
    units, state = supervised
    write_units(units, "demo.target", {"sleeper.service": """\
        [Service]
        ExecStart=/bin/sleep 60
        """}, {})
    args = ["--units", str(units), "--target", "demo.target", "--state-dir", str(state)]
    assert stairs("up", *args).returncode == 0
    sleeper = state_of(state)["sleeper.service"]["pid"]
    supervisor = int((state / "supervisor.pid").read_text())
    os.kill(supervisor, 9)  # no chance to stop its units
    wait_for(lambda: stairs("ps", "--state-dir", str(state)).returncode == 3, 10,
             "the supervisor to be gone")
    ps = stairs("ps", "--state-dir", str(state))
    assert "left sleeper.service running" in ps.stdout, ps.stdout
    again = stairs("up", *args)
    assert again.returncode == 0 and "left running: sleeper.service" in again.stdout
    assert not Path(f"/proc/{sleeper}").exists() or \
        Path(f"/proc/{sleeper}/stat").read_text().split(") ")[1][0] == "Z"
    assert state_of(state)["sleeper.service"]["pid"] != sleeper
