"""CPU time of the stack's processes and the simulator's loop sections, per control period.

Shared by ``bench/stack.py`` and ``bench/sim_lockstep.py``: CPU seconds from
``/proc`` (Linux), child processes (the simulator's render worker), and the
simulator heartbeat's ``time_us.<section>`` / ``cpu_us.<section>`` counters
turned into milliseconds per control period.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

from protocol import Heartbeat


def cpu_seconds(pid: int) -> float | None:
    """CPU time [s] (user + system) a process has used so far; None if it is gone."""
    try:
        with open(f"/proc/{pid}/stat") as handle:
            fields = handle.read().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def child_pids(pid: int) -> list[int]:
    """Child processes of ``pid`` (Linux /proc), e.g. the simulator's render worker."""
    try:
        tasks = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return []
    out: list[int] = []
    for task in tasks:
        try:
            with open(f"/proc/{pid}/task/{task}/children") as handle:
                out += [int(child) for child in handle.read().split()]
        except OSError:
            continue
    return out


def cpu_snapshot(processes: Sequence[tuple[str, int]], with_children: str = "sim",
                 children_label: str = "render") -> dict[str, float]:
    """CPU seconds used so far by each named process; ``with_children``'s children apart."""
    out: dict[str, float] = {}
    for name, pid in processes:
        pids = [(name, pid)]
        if name == with_children:
            pids += [(children_label, child) for child in child_pids(pid)]
        for label, one in pids:
            used = cpu_seconds(one)
            if used is not None:
                out[label] = out.get(label, 0.0) + used
    return out


def per_period_ms(beats: list[tuple[float, Heartbeat]], start: float, end: float,
                  ) -> dict[str, float]:
    """The sim's main loop per control period [ms] by section, between two wall times.

    From the first heartbeat at or after ``start`` to the last one at or before
    ``end``: ``time_us.<section>`` (wall, as ``<section>``) and ``cpu_us.<section>``
    (the loop thread's CPU, as ``cpu_<section>``) over ``ticks``; empty if the
    simulator reports no sections or too few heartbeats fell inside.
    """
    inside = [hb for t, hb in beats if start <= t <= end]
    if len(inside) < 2:
        return {}
    first, last = inside[0].counters, inside[-1].counters
    periods = last.get("ticks", 0) - first.get("ticks", 0)
    if periods <= 0:
        return {}
    out = {}
    for key in sorted(last):
        kind, _, section = key.partition(".")
        if kind in ("time_us", "cpu_us"):
            name = section if kind == "time_us" else f"cpu_{section}"
            out[name] = (last[key] - first.get(key, 0)) / periods / 1e3
    return out
