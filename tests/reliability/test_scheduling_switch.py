"""The benchmark's switch of a running daemon's scheduling (bench/faults.py --load-alternate).

The configurations the load phase compares in turns must really be what the
running processes get, and switching back must restore the inherited ones,
for every thread and the child processes (the simulator's render worker).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest

from runtime.supervisor.scheduling import ProcessScheduling
from tests.reliability.scheduling_switch import apply_running, can_switch, describe

CHILD = ("import subprocess, sys, threading, time\n"
         "threading.Thread(target=time.sleep, args=(30,), daemon=True).start()\n"
         "worker = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(30)'])\n"
         "print(worker.pid, flush=True)\n"
         "time.sleep(30)\n")


@pytest.mark.skipif(not can_switch(), reason="switching back needs root")
def test_a_running_process_takes_each_configuration_and_goes_back():
    base = os.getpriority(os.PRIO_PROCESS, 0)
    proc = subprocess.Popen([sys.executable, "-c", CHILD], stdout=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        worker = int(proc.stdout.readline())
        time.sleep(0.2)
        units = ProcessScheduling(nice=max(10, base), cpu_weight=20, policy="batch")
        apply_running(proc.pid, units, base, slice_us=300)
        for pid in (proc.pid, worker):  # the child process too
            seen = describe(pid)
            assert seen["nice"] == max(10, base) and seen["policy"] == os.SCHED_BATCH, seen
            assert seen["slice_us"] in (300, None), seen
        assert describe(proc.pid)["autogroup_nice"] == 7
        threads = os.listdir(f"/proc/{proc.pid}/task")
        assert len(threads) >= 2 and all(
            os.sched_getscheduler(int(t)) == os.SCHED_BATCH for t in threads)
        apply_running(proc.pid, ProcessScheduling(), base, slice_us=0, realtime=50)
        assert os.sched_getscheduler(proc.pid) == os.SCHED_FIFO
        assert os.sched_getscheduler(worker) == os.SCHED_OTHER  # the worker stays fair
        apply_running(proc.pid, ProcessScheduling(), base, slice_us=0)
        back = describe(proc.pid)
        assert back["nice"] == base and back["policy"] == os.SCHED_OTHER, back
        assert back["autogroup_nice"] == 0 and back["slice_us"] != 300, back  # the default
    finally:
        os.killpg(proc.pid, 9)
        proc.wait(10)
