"""Where one replan's latency went, phase by phase: the record ``bench/explore.py`` prints."""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass


@dataclass
class ReplanTiming:
    """Where one replan's latency went, phase by phase [ms] (wall time, monotonic clock).

    From the depth frame newest in the map the replan was decided on to the
    gait's PlanAck: ``fuse`` (the frame's arrival to its fusion), ``wait`` (its
    fusion to the trigger check, which runs at landings), ``check`` (the
    trigger decision: the map and R1-R3 on the remaining steps), then the
    replan: ``map`` (the planning map), ``zone`` (safe zones), ``checker``
    (the step checker's tables), ``field`` (the staging distance field),
    ``tables`` (the A* heuristic tables), ``search`` (the search itself),
    ``progress`` (whether a new stage gets farther), ``message`` (plan and tree
    messages), ``ack`` (the plan sent to the gait's PlanAck: its validation and
    join). ``cpu_ms``: the planning thread's CPU time from the check on (the
    figure the machine's load does not inflate).
    """

    phases: dict[str, float] = dataclasses.field(default_factory=dict)
    # [s] the planning thread's CPU time when the check began (load-independent figure)
    cpu_started: float = dataclasses.field(default_factory=time.thread_time)

    @property
    def cpu_ms(self) -> float:
        """[ms] CPU time of the planning thread since the check began."""
        return 1e3 * (time.thread_time() - self.cpu_started)

    def add(self, phase: str, ms: float) -> None:
        """Add ``ms`` [ms] to ``phase``."""
        self.phases[phase] = self.phases.get(phase, 0.0) + ms

    def since(self, phase: str, started: float) -> float:
        """Add the time since ``started`` [s, monotonic] to ``phase``; now [s]."""
        now = time.monotonic()
        self.add(phase, 1e3 * (now - started))
        return now

    @property
    def total_ms(self) -> float:
        """[ms] the frame's arrival to the PlanAck."""
        return sum(self.phases.values())

    @property
    def replan_ms(self) -> float:
        """[ms] the replan itself: its start to the PlanAck (the trigger decided)."""
        return sum(v for k, v in self.phases.items() if k not in ("fuse", "wait", "check"))

    def text(self) -> str:
        """``phase ms, ...`` in the order the phases ran."""
        return ", ".join(f"{k} {v:.0f}" for k, v in self.phases.items())
