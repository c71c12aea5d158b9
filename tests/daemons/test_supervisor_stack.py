"""`stairs up` on the shipped unit files: the four daemons READY, one killed and restarted, down.

The units in config/systemd/ are used as they are; a drop-in folder (as
`systemctl edit` writes one) gives each daemon private loopback ports through
$STAIRS_ARGS, so the test never meets another stack on the default ports.
"""

import json
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from runtime.launch import free_tcp_port

ROOT = Path(__file__).resolve().parents[2]
STAIRS = [sys.executable, "-m", "runtime.cli"]
DAEMONS = ("planner", "gait", "sim", "viz")


def stairs(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*STAIRS, *args], capture_output=True, text=True, timeout=timeout,
                          cwd=ROOT)


def units_now(state: Path) -> dict[str, dict]:
    ps = stairs("ps", "--json", "--state-dir", str(state))
    assert ps.returncode == 0, ps.stdout + ps.stderr
    return {u["short_name"]: u for u in json.loads(ps.stdout)["units"]}


def write_drop_ins(folder: Path, tmp: Path) -> dict[str, int]:
    ports = {name: free_tcp_port() for name in DAEMONS}
    for name, port in ports.items():
        others = ",".join(f"'tcp/127.0.0.1:{p}'" for n, p in ports.items() if n != name)
        args = (f"--set bus.listen=['tcp/127.0.0.1:{port}'] --set bus.connect=[{others}] "
                f"--set bus.zenoh_config=''")
        if name == "viz":
            args += f" --set recording='{tmp / 'live.rrd'}'"
        drop_in = folder / f"stairs-{name}.service.d"
        drop_in.mkdir(parents=True)
        (drop_in / "test-ports.conf").write_text(f'[Service]\nEnvironment="STAIRS_ARGS={args}"\n')
    return ports


@pytest.fixture
def stack_dirs(tmp_path):
    drop_ins, state = tmp_path / "drop-ins", tmp_path / "state"
    ports = write_drop_ins(drop_ins, tmp_path)
    yield drop_ins, state, ports
    stairs("down", "--state-dir", str(state), "--timeout", "15", timeout=60)


def test_stairs_up_ps_restart_status_down_on_the_shipped_units(stack_dirs):
    drop_ins, state, ports = stack_dirs
    up = stairs("up", "--units", str(drop_ins), "--state-dir", str(state), timeout=150)
    assert up.returncode == 0, up.stdout + up.stderr
    ready = re.search(r"stack up: 4 units ready in ([\d.]+) s", up.stdout)
    assert ready, up.stdout
    print(f"stairs up: READY in {ready.group(1)} s")

    units = units_now(state)
    assert set(units) == set(DAEMONS)
    for name, unit in units.items():
        assert (unit["active"], unit["sub"]) == ("active", "running"), (name, unit)
        assert unit["restarts"] == 0 and unit["ready_s"] > 0
        assert unit["sources"][0] == str(ROOT / "config" / "systemd" / f"stairs-{name}.service")
        assert unit["sources"][1].endswith(f"stairs-{name}.service.d/test-ports.conf")
    table = stairs("ps", "--state-dir", str(state)).stdout
    assert table.count("active (running)") == 4, table

    # The daemons are on the bus, with their counters.
    connect = [a for p in ports.values() for a in ("--connect", f"tcp/127.0.0.1:{p}")]
    status = stairs("status", *connect, timeout=60)
    assert status.returncode == 0, status.stdout + status.stderr
    for name in DAEMONS:
        assert re.search(rf"^{name}\s+\w+\s+up\s+[\d.]+ s$", status.stdout, re.M), status.stdout
    for counter in ("frames_fused=", "overruns=", "ticks=", "rejected_messages="):
        assert counter in status.stdout, status.stdout

    # A crash (SIGKILL is not a clean exit): Restart=on-failure brings it back after RestartSec.
    victim = units["viz"]["pid"]
    subprocess.run(["kill", "-KILL", str(victim)], check=True, timeout=10)
    restarted = None
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        polled = json.loads((state / "state.json").read_text())["units"]
        viz = next(u for u in polled if u["short_name"] == "viz")
        if viz["restarts"] == 1 and viz["active"] == "active":
            restarted = viz
            break
        time.sleep(0.2)
    assert restarted is not None, "viz was not restarted"
    assert restarted["pid"] != victim
    others = units_now(state)
    assert all(others[n]["pid"] == units[n]["pid"] for n in ("planner", "gait", "sim"))
    log = stairs("logs", "viz", "--state-dir", str(state), "-n", "0").stdout
    assert f"main process {victim} exited, signal=KILL (result signal)" in log
    assert "Restart=on-failure: restarting in 1 s" in log

    pids = [u["pid"] for u in units_now(state).values()]
    started = time.monotonic()
    down = stairs("down", "--state-dir", str(state), timeout=60)
    took = time.monotonic() - started
    assert down.returncode == 0, down.stdout + down.stderr
    assert took < 12.0, f"stairs down took {took:.1f} s (TimeoutStopSec=5s each, at once)"
    for pid in pids:
        try:
            stat = Path(f"/proc/{pid}/stat").read_text()
        except FileNotFoundError:
            continue
        assert stat[stat.rfind(")") + 2] == "Z", f"daemon pid {pid} outlived stairs down"
    assert stairs("ps", "--state-dir", str(state)).returncode == 3
