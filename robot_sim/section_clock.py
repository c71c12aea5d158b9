"""Where a loop's time goes: wall and CPU seconds per named section, summed since the start.

The sim daemon charges each stretch of its main loop to a section (waiting
for the command, physics, publishing the state, ...) and reports the totals in
its heartbeat as ``time_us.<section>`` (wall time) and ``cpu_us.<section>``
(the loop thread's own CPU time: on a loaded machine the wall time also holds
the waits for a core, the CPU time does not). The difference of two heartbeats
over the ticks between them is the time per control period, by section
(``bench/stack.py`` prints it). A lap costs three clock reads, well under a
microsecond: cheap enough for every period.
"""

from __future__ import annotations

import time


class SectionClock:
    """Charges the time between successive :meth:`lap` calls to named sections.

    Call :meth:`lap` from one thread only (the loop's): its CPU clock is that
    thread's. Another thread may read the totals at any time.
    """

    def __init__(self, sections: tuple[str, ...]) -> None:
        """Start the clock; ``sections`` are every name :meth:`lap` will be given."""
        if len(set(sections)) != len(sections) or not sections:
            raise ValueError(f"sections must be distinct names, got {sections}")
        # the keys never change after this: reading them from another thread is safe
        self._wall = dict.fromkeys(sections, 0.0)  # [s]
        self._cpu = dict.fromkeys(sections, 0.0)  # [s] of the lapping thread
        self._last_wall = time.perf_counter()
        self._last_cpu = time.thread_time()

    def restart(self) -> None:
        """Charge nothing for the time since the last lap (call from the lapping thread)."""
        self._last_wall = time.perf_counter()
        self._last_cpu = time.thread_time()

    def lap(self, section: str) -> None:
        """Charge the time since the previous lap (or the start) to ``section``."""
        wall, cpu = time.perf_counter(), time.thread_time()
        self._wall[section] += wall - self._last_wall
        self._cpu[section] += cpu - self._last_cpu
        self._last_wall, self._last_cpu = wall, cpu

    def totals_us(self) -> dict[str, int]:
        """Counters: ``time_us.<section>`` (wall) and ``cpu_us.<section>``, in microseconds."""
        out = {f"time_us.{name}": int(s * 1e6) for name, s in self._wall.items()}
        out.update({f"cpu_us.{name}": int(s * 1e6) for name, s in self._cpu.items()})
        return out
