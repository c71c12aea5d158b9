"""The shipped unit files verify with systemd-analyze (warnings count as failures)."""

import configparser
import shutil
import subprocess
from pathlib import Path

import pytest

from tests.environment import missing

ROOT = Path(__file__).resolve().parents[2]
UNITS = sorted((ROOT / "config" / "systemd").glob("*.service"))


def test_every_daemon_has_a_unit():
    names = {u.name for u in UNITS}
    assert names == {"stairs-planner.service", "stairs-gait.service", "stairs-sim.service",
                     "stairs-viz.service"}


@pytest.mark.parametrize("unit", UNITS, ids=lambda p: p.name)
def test_unit_declares_notify_watchdog_restart_and_config(unit):
    parser = configparser.ConfigParser(strict=False, interpolation=None)
    parser.optionxform = str  # type: ignore[assignment,method-assign]
    parser.read(unit)
    service = parser["Service"]
    assert service["Type"] == "notify"
    assert service["WatchdogSec"].rstrip("s").isdigit()
    assert service["Restart"] == "on-failure"
    exec_start = service["ExecStart"].split()
    assert exec_start[0].startswith("/")
    config = exec_start[exec_start.index("--config") + 1]
    assert config.startswith("/opt/stairs/config/")
    assert (ROOT / config.removeprefix("/opt/stairs/")).is_file(), "config path must exist"


@pytest.mark.parametrize("unit", UNITS, ids=lambda p: p.name)
def test_systemd_analyze_verify(unit, tmp_path):
    if shutil.which("systemd-analyze") is None:
        missing("systemd-analyze (apt-get install systemd)")
    # Install as the README says: the checkout replaces /opt/stairs.
    rendered = tmp_path / unit.name
    rendered.write_text(unit.read_text().replace("/opt/stairs", str(ROOT)))
    (tmp_path / "stairs.target").write_text((ROOT / "config/systemd/stairs.target").read_text())
    result = subprocess.run(["systemd-analyze", "verify", str(rendered)], capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    relevant = [line for line in result.stderr.splitlines() if unit.name in line
                or "stairs" in line]
    assert not relevant, "\n".join(relevant)
