"""Units' Nice=/CPUWeight=/CPUSchedulingPolicy=/IOSchedulingClass=: applied by `stairs up` and the launcher.

The best-effort daemons (planner, viz) must yield the CPU to the simulator and
the gait loop on a shared host without privileges: a lower priority of their
own, and, since each daemon leads its own session (its own autogroup, which
competes with every other session at equal weight whatever the niceness),
their unit's ``CPUWeight=`` on the session's autogroup.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from runtime.launch import DaemonSpec, unit_environment, unit_scheduling
from runtime.supervisor.scheduling import (
    EXIT_SETSCHEDULER,
    SLICE_ENV,
    ProcessScheduling,
    nice_for_weight,
    wrap_command,
)
from runtime.supervisor.units import UnitError, load_unit
from tests.daemons.test_supervisor import polled, stairs, supervised, wait_for, write_units

ROOT = Path(__file__).resolve().parents[2]
PROBE = ("import json, os, sys\n"
         "json.dump({'nice': os.getpriority(os.PRIO_PROCESS, 0),"
         " 'policy': os.sched_getscheduler(0), 'pid': os.getpid(),"
         " 'autogroup': open('/proc/self/autogroup').read().split()[-1]},"
         " open(sys.argv[1], 'w'))\n")

__all__ = ["supervised"]  # the fixture, imported for the supervisor test below


def _probe(scheduling: ProcessScheduling, out: Path) -> dict:
    result = subprocess.run(wrap_command(scheduling, [sys.executable, "-c", PROBE, str(out)]),
                            cwd=ROOT, capture_output=True, text=True, timeout=30,
                            start_new_session=True)
    assert result.returncode == 0, result.stderr
    return json.loads(out.read_text())


def test_the_shipped_units_make_the_planner_and_viz_yield_and_leave_gait_and_sim_alone():
    planner, viz = unit_scheduling(["daemon", "planner"]), unit_scheduling(["daemon", "viz"])
    for best_effort in (planner, viz):
        assert best_effort.nice is not None and best_effort.nice > 0
        assert best_effort.cpu_weight is not None and best_effort.cpu_weight < 100
        assert best_effort.policy == "batch"
    for robot_side in (["daemon", "gait"], ["sim", "serve"]):
        assert unit_scheduling(robot_side).empty  # the defaults: nothing lowered
        assert unit_environment(robot_side)["PYTHONUNBUFFERED"] == "1"  # the unit's own
        assert DaemonSpec("r", robot_side, port=1).environment == unit_environment(robot_side)
        assert SLICE_ENV not in unit_environment(robot_side)  # measured, not shipped
    assert unit_scheduling(["goal", "1", "0"]).empty  # a client, no unit
    assert DaemonSpec("p", ["daemon", "planner"], port=1).scheduling == planner


def test_cpu_weight_maps_to_the_niceness_of_the_nearest_cfs_weight():
    assert [nice_for_weight(w) for w in (100, 20, 10, 1, 1000, 10000)] == [0, 7, 10, 19, -10, -20]


def test_a_launched_child_runs_with_its_units_settings_in_its_own_session(tmp_path):
    ours = Path("/proc/self/autogroup").read_text()
    seen = _probe(ProcessScheduling(nice=10, cpu_weight=20, policy="batch", io_class="idle"),
                  tmp_path / "probe.json")
    assert seen["nice"] == max(10, os.getpriority(os.PRIO_PROCESS, 0))
    assert seen["policy"] == os.SCHED_BATCH
    assert seen["autogroup"] == "7"  # CPUWeight=20 on the session's autogroup
    assert Path("/proc/self/autogroup").read_text() == ours  # the launcher's is untouched


def test_a_child_without_settings_runs_the_command_unchanged(tmp_path):
    command = [sys.executable, "-c", PROBE, str(tmp_path / "p.json")]
    assert wrap_command(ProcessScheduling(), command) == command


def test_bad_settings_are_one_line_errors_naming_file_line_and_key(tmp_path):
    (tmp_path / "bad.service").write_text("[Service]\nExecStart=/bin/true\nNice=30\n")
    with pytest.raises(UnitError) as bad:
        load_unit("bad.service", [tmp_path])
    assert "bad.service:3" in str(bad.value) and "Nice=30" in str(bad.value)
    (tmp_path / "prio.service").write_text("[Service]\nExecStart=/bin/true\n"
                                           "CPUSchedulingPriority=50\n")
    with pytest.raises(UnitError, match="CPUSchedulingPolicy=fifo or rr"):
        load_unit("prio.service", [tmp_path])
    trampoline = subprocess.run(
        [sys.executable, "-m", "runtime.supervisor.scheduling", "--policy", "fast", "--",
         "/bin/true"], cwd=ROOT, capture_output=True, text=True, timeout=30)
    assert trampoline.returncode == 2 and len(trampoline.stderr.strip().splitlines()) == 1


@pytest.mark.skipif(os.geteuid() != 0, reason="needs root to become another user")
def test_an_unprivileged_service_keeps_its_priority_where_it_may_not_raise_it(tmp_path):
    # As user nobody: Nice=-5 and CPUWeight=1000 ask for more than RLIMIT_NICE allows: the
    # start goes on at the inherited priority, with a line saying so; fifo fails the start.
    drop = ["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups"]
    shell_probe = ["/bin/sh", "-c", "nice; cat /proc/self/autogroup"]  # as user nobody
    result = subprocess.run(drop + wrap_command(ProcessScheduling(nice=-5, cpu_weight=1000),
                                                shell_probe),
                            cwd=ROOT, capture_output=True, text=True, timeout=30,
                            start_new_session=True)
    if result.returncode != 0 and "setpriv" in result.stderr:
        pytest.skip(f"setpriv unusable here: {result.stderr.strip()}")
    assert result.returncode == 0, result.stderr
    nice, autogroup = result.stdout.split("\n")[:2]
    assert int(nice) == os.getpriority(os.PRIO_PROCESS, 0) and autogroup.endswith("nice 0")
    assert "RLIMIT_NICE" in result.stderr and "may ask" in result.stderr
    fifo = subprocess.run(drop + wrap_command(ProcessScheduling(policy="fifo", priority=50),
                                              ["/bin/true"]),
                          cwd=ROOT, capture_output=True, text=True, timeout=30)
    assert fifo.returncode == EXIT_SETSCHEDULER and "CPUSchedulingPolicy=fifo" in fifo.stderr


def test_stairs_up_starts_a_service_with_its_units_scheduling(supervised):
    units, state = supervised
    write_units(units, "demo.target", {"probe.service": """\
        [Service]
        Type=simple
        WorkingDirectory=@ROOT@
        ExecStart=@PY@ @DIR@/probe.py @DIR@/seen.json
        Nice=12
        CPUWeight=10
        CPUSchedulingPolicy=idle
        """}, {"probe.py": PROBE + "import time\ntime.sleep(30)\n"})
    up = stairs("up", "--units", str(units), "--target", "demo.target", "--state-dir", str(state))
    assert up.returncode == 0, up.stdout + up.stderr
    seen = wait_for(lambda: (units / "seen.json").exists()
                    and json.loads((units / "seen.json").read_text()), 20, "the probe's report")
    assert seen["nice"] == max(12, os.getpriority(os.PRIO_PROCESS, 0))
    assert seen["policy"] == os.SCHED_IDLE and seen["autogroup"] == "10"
    assert polled(state)["probe.service"]["pid"] == seen["pid"]  # the main pid, after the exec
