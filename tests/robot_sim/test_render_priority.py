"""In lockstep the render worker yields the CPU to the physics-bus-gait chain."""

from __future__ import annotations

import logging
import os
import subprocess
import sys

import numpy as np

from robot_sim import model
from robot_sim.daemon import lower_priority
from tests.robot_sim.test_daemon import Harness

NICE = 10


def _nice(pid: int) -> int:
    return os.getpriority(os.PRIO_PROCESS, pid)


def test_every_thread_of_a_process_is_lowered():
    child = subprocess.Popen([sys.executable, "-c", (
        "import threading, time\n"
        "threading.Thread(target=time.sleep, args=(30,), daemon=True).start()\n"
        "time.sleep(30)\n")])
    try:
        threads = []
        while len(threads) < 2 and child.poll() is None:  # wait for its second thread
            threads = os.listdir(f"/proc/{child.pid}/task")
        before = {tid: _nice(int(tid)) for tid in threads}
        lower_priority(child.pid, 3, logging.getLogger("test"))
        for tid, nice in before.items():
            assert _nice(int(tid)) == min(19, nice + 3)
    finally:
        child.kill()
        child.wait(5)


def test_lockstep_render_worker_runs_at_a_lower_priority_and_still_renders_every_frame():
    harness = Harness("stair-climbing-unknown.toml", 'clock="lockstep"',
                      'camera.resolution="qvga"', "camera.only_when_subscribed=false")
    try:
        harness.next_state()
        assert harness.daemon.worker is not None
        worker = harness.daemon.worker.process.pid
        assert _nice(worker) == min(19, _nice(0) + NICE)
        for _ in range(12):  # 0.12 s at 30 Hz: frames due at 0, 1/30, 2/30, 3/30 s
            harness.command(model.STAND_POSTURE)
        frames = [harness.frames.get(timeout=20.0) for _ in range(4)]
    finally:
        harness.close()
    assert all(frame.depth.shape == (240, 320) and np.any(frame.depth) for frame in frames)
