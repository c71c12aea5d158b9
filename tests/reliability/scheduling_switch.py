"""Switch the CPU scheduling of running daemons, so that configurations are compared under one load.

A benchmark on a shared host sees other users' work come and go from minute
to minute: load averages of 5 and 25 in one half hour. Runs one after the
other therefore compare loads, not configurations. :func:`apply_running`
gives processes that already run the settings of a configuration (every
thread's niceness, policy and scheduler slice, the session's autogroup
niceness for ``CPUWeight=``), so one stack can alternate configurations every
few seconds while it walks.

The configurations compared are what an unprivileged user can set at start;
switching back (lowering a niceness again) needs privileges (root or
``CAP_SYS_NICE``): :func:`can_switch` says whether this process has them.
"""

from __future__ import annotations

import os

from runtime.supervisor.scheduling import (
    CPU_POLICIES,
    ProcessScheduling,
    use_fair_slice,
)


def can_switch() -> bool:
    """Whether this process may raise priorities again (it must, to switch back and forth)."""
    return os.geteuid() == 0


def _threads(pid: int) -> list[int]:
    try:
        return [int(t) for t in os.listdir(f"/proc/{pid}/task")]
    except OSError:  # the process ended
        return []


def _descendants(pid: int) -> list[int]:
    """``pid`` and its children's processes, recursively (the simulator's render worker)."""
    out, todo = [], [pid]
    while todo:
        current = todo.pop()
        out.append(current)
        for tid in _threads(current):
            try:
                todo += [int(c) for c in open(f"/proc/{current}/task/{tid}/children").read().split()]
            except OSError:
                continue
    return out


def apply_running(pid: int, scheduling: ProcessScheduling, base_nice: int,
                  slice_us: int, realtime: int = 0) -> None:
    """Give process ``pid`` (every thread, its session's autogroup) these settings.

    Args:
        pid: A daemon that leads its own session (its child processes get the same).
        scheduling: Its unit's settings; empty: the inherited ones (``base_nice``, the
            normal policy, autogroup niceness 0).
        base_nice: The niceness it inherited (the benchmark's own).
        slice_us: Scheduler slice [us]; 0: the kernel's default.
        realtime: SCHED_FIFO priority for the process' own threads (not its children:
            the simulator's render worker stays best-effort); 0: none.
    """
    nice = base_nice if scheduling.nice is None else max(base_nice, scheduling.nice)
    policy = CPU_POLICIES[scheduling.policy or "other"]
    group_nice = scheduling.autogroup_nice or 0
    try:
        with open(f"/proc/{pid}/autogroup", "w") as handle:
            handle.write(str(group_nice))
    except OSError:  # the process ended, or no autogroups
        pass
    own = set(_threads(pid))
    for tid in (t for process in _descendants(pid) for t in _threads(process)):
        try:
            if realtime and tid in own:
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(realtime))
                continue
            os.sched_setscheduler(tid, policy, os.sched_param(0))
            os.setpriority(os.PRIO_PROCESS, tid, nice)
            use_fair_slice(slice_us, tid)
        except OSError:  # the thread ended meanwhile
            continue


def describe(pid: int) -> dict[str, object]:
    """What a process runs with now (its main thread, its autogroup): for the log."""
    try:
        group = open(f"/proc/{pid}/autogroup").read().split()[-1]
        sched = open(f"/proc/{pid}/sched").read()
    except OSError:
        return {}
    slice_ns = next((int(line.split(":")[1]) for line in sched.splitlines()
                     if line.startswith("se.slice")), None)
    return {"nice": os.getpriority(os.PRIO_PROCESS, pid), "policy": os.sched_getscheduler(pid),
            "autogroup_nice": int(group),
            "slice_us": None if slice_ns is None else slice_ns // 1000}
