"""A daemon's watchdog tells a busy worker from a hung one (runtime.service.WorkerProgress).

A plan bounded by its thread's CPU time (``busy(..., cpu=True)``) may run past
its budget in wall time on a loaded host: the worker is not stalled while its
thread keeps computing; it is once the thread blocks (hung) or has used its
whole CPU budget.
"""

from __future__ import annotations

import threading
import time

from runtime.service import WorkerProgress

LIMIT_S = 2.0  # [s] silence that counts as stalled (daemons: twice the watchdog interval;
#   a host at load 15 left a computing thread without CPU for over 1 s)


def _spin(seconds: float) -> None:
    end = time.thread_time() + seconds
    while time.thread_time() < end:
        pass


def _starved(cpu_s: float, wall_s: float, slices: int = 20) -> None:
    """Compute ``cpu_s`` of CPU spread over ``wall_s``: a thread on a loaded host."""
    for _ in range(slices):
        _spin(cpu_s / slices)
        time.sleep(max(0.0, (wall_s - cpu_s) / slices))


def _run_in_thread(progress: WorkerProgress, work, budget_s: float, cpu: bool,
                   checks: list[dict[str, float]], limit_s: float = LIMIT_S) -> None:
    started = threading.Event()

    def worker() -> None:
        with progress.busy("planning", budget_s, cpu=cpu):
            started.set()
            work()

    thread = threading.Thread(target=worker, daemon=True)
    progress.watch("planning")
    thread.start()
    started.wait(5.0)
    while thread.is_alive():
        checks.append(progress.stalled(limit_s))
        time.sleep(0.05)
    thread.join(10.0)


def test_a_starved_worker_computing_past_its_budget_in_wall_time_is_not_stalled():
    progress = WorkerProgress()
    checks: list[dict[str, float]] = []
    # 0.4 s of CPU over 3 s of wall time against a 1 s budget: it is busy, not hung
    _run_in_thread(progress, lambda: _starved(0.4, 3.0), budget_s=1.0, cpu=True, checks=checks)
    assert len(checks) >= 20
    assert not any(checks)


def test_a_blocked_worker_is_stalled_once_its_wall_budget_is_over():
    progress = WorkerProgress()
    checks: list[dict[str, float]] = []
    _run_in_thread(progress, lambda: time.sleep(3.0), budget_s=0.1, cpu=True, checks=checks)
    assert any("planning" in c for c in checks)
    assert not checks[0]  # within its budget at first


def test_a_worker_past_its_cpu_budget_is_stalled():
    progress = WorkerProgress()
    checks: list[dict[str, float]] = []
    # 1.2 s of CPU against a 0.3 s budget, watched with a 0.5 s limit: once the budget is
    # used and 0.5 s passed, it counts as stalled although it still computes
    _run_in_thread(progress, lambda: _spin(1.2), budget_s=0.3, cpu=True, checks=checks,
                   limit_s=0.5)
    assert any("planning" in c for c in checks[-5:])


def test_a_wall_budget_without_cpu_is_what_it_was():
    progress = WorkerProgress()
    checks: list[dict[str, float]] = []
    _run_in_thread(progress, lambda: _starved(0.4, 3.0), budget_s=1.0, cpu=False,
                   checks=checks)
    assert any("planning" in c for c in checks)
