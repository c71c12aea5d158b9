"""The referee of a simulated run: falls, torso tilt, where each foot really landed.

It reads simulator ground truth, which is why it lives in the simulator and
its findings leave the process only as a file written at exit (``--judge-out``),
never on the bus: no controller can see them. ``stairs sim run`` compares the
landings with the plan.

A landing is detected from the soles' clearance above the ground-truth terrain
(with hysteresis): a foot that was up comes down; its pose is taken
``settle_s`` after touch-down (or when it lifts again, if sooner), when it
carries the robot flat on the ground.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from protocol.scenario import Scenario
from robot_sim.ground_truth import GroundTruth

UP_CLEARANCE = 0.010  # [m] a sole centre this far above the terrain is in the air
DOWN_CLEARANCE = 0.003  # [m] and this close is on it
MIN_AIR_S = 0.15  # [s] shorter lifts are a rocking foot, not a step (t_SS >= 0.30 s)
SETTLE_S = 0.10  # [s] after touch-down, the landing pose is read


@dataclass
class _FootTrack:
    up: bool = False
    lift_t: float = 0.0
    touch_down_t: float | None = None
    recorded: bool = True


@dataclass
class RunJudge:
    """Watches ground truth every control period; summarises the run."""

    scenario: Scenario
    max_tilt_deg: float = 0.0
    landings: list[dict[str, Any]] = field(default_factory=list)
    fell: bool = False
    fall_reason: str = ""
    t: float = 0.0
    last: GroundTruth | None = None
    # moved box (patch index) -> [first contact with the robot [s], periods in contact]
    box_contacts: dict[int, list[float]] = field(default_factory=dict)
    box_contact_links: dict[int, set[str]] = field(default_factory=dict)  # which links touched
    _feet: dict[str, _FootTrack] = field(default_factory=lambda: {"left": _FootTrack(),
                                                                   "right": _FootTrack()})

    def __post_init__(self) -> None:
        """Remember where the boxes stood (``scenario`` follows the world as boxes move)."""
        self._start_patches = self.scenario.patches

    def update(self, truth: GroundTruth) -> None:
        """Look at one instant."""
        self.t = truth.t
        self.last = truth
        self.max_tilt_deg = max(self.max_tilt_deg, truth.torso_tilt_deg)
        for side, sole in truth.soles.items():
            track = self._feet[side]
            x, y, z = (float(v) for v in sole.position)
            clearance = z - float(self.scenario.ground_height(x, y))
            if not track.up and clearance > UP_CLEARANCE:
                if not track.recorded:
                    self._record(side, truth)  # lifted again before settling
                track.up = True
                track.lift_t = truth.t
            elif track.up and clearance < DOWN_CLEARANCE:
                track.up = False
                if truth.t - track.lift_t >= MIN_AIR_S:
                    track.touch_down_t = truth.t
                    track.recorded = False
            if (not track.recorded and track.touch_down_t is not None
                    and truth.t - track.touch_down_t >= SETTLE_S):
                self._record(side, truth)

    def _record(self, side: str, truth: GroundTruth) -> None:
        track = self._feet[side]
        track.recorded = True
        pose = truth.soles[side].xyz_yaw()
        self.landings.append({"side": side, "t": round(truth.t, 4),
                              **{k: float(v) for k, v in zip("xyz", pose[:3], strict=True)},
                              "yaw": float(pose[3])})

    def box_touched(self, index: int, links: list[str]) -> None:
        """The robot's ``links`` touch box ``index``, one that has moved, at this instant."""
        contact = self.box_contacts.setdefault(index, [self.t, 0])
        contact[1] += 1
        self.box_contact_links.setdefault(index, set()).update(links)

    def fall(self, reason: str) -> None:
        """The simulator declared a fall."""
        self.fell = True
        self.fall_reason = reason

    def summary(self) -> dict[str, Any]:
        """JSON-friendly findings."""
        final = None
        if self.last is not None:
            left = self.last.soles["left"].xyz_yaw()
            right = self.last.soles["right"].xyz_yaw()
            yaw = float(np.arctan2(np.sin(left[3]) + np.sin(right[3]),
                                   np.cos(left[3]) + np.cos(right[3])))
            final = [*(0.5 * (left[:3] + right[:3])).tolist(), yaw]
        return {"scenario": self.scenario.name, "fell": self.fell,
                "fall_reason": self.fall_reason, "max_torso_tilt_deg": self.max_tilt_deg,
                "sim_time_s": self.t, "landings": self.landings, "final_midpoint": final,
                "moved_boxes": [{"patch": i, "center": list(p.center), "yaw": p.yaw}
                                for i, p in enumerate(self.scenario.patches)
                                if p != self._start_patches[i]],
                "moved_box_contacts": [{"patch": i, "first_t": round(c[0], 3),
                                        "periods": int(c[1]),
                                        "links": sorted(self.box_contact_links.get(i, ()))}
                                       for i, c in sorted(self.box_contacts.items())]}

    def write(self, path: str) -> None:
        """Write the summary atomically."""
        directory = os.path.dirname(os.path.abspath(path))
        os.makedirs(directory, exist_ok=True)
        tmp = path + ".tmp"
        with open(tmp, "w") as handle:
            json.dump(self.summary(), handle, indent=1)
        os.replace(tmp, path)


def read_judge_file(path: str | Path) -> dict[str, Any]:
    """The findings :meth:`RunJudge.write` left at ``path``; empty when there are none.

    A simulator that died before its exit wrote nothing (or a file cut short):
    the run is then judged on no landings, no fall and no final stance.
    """
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}
