"""The fault benchmark's stalls phase: the walking controller goes quiet mid-walk (offline).

Stops spread over a flat walk and the 4 cm staircase in pybullet
(``tests/reliability/gait_stall_trials.py``); each later period runs on what
the robot's driver makes of the silence (``robot_sim.command_loss``): falls,
and whether the robot stands on both feet within its stop time; in a full run
also against the driver holding the last targets.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]  # bench/support/ -> the checkout
sys.path.insert(0, str(ROOT))  # the stall trials live beside the tests that use them

import numpy as np  # noqa: E402

from .fault_log import log  # noqa: E402


def stalls_phase(quick: bool) -> dict[str, Any]:
    """Stops spread over two walks, under the shipped driver and (full run) holding."""
    from robot_sim.command_loss import CommandLossParams
    from tests.reliability.gait_stall_trials import FLAT_WALK as FLAT
    from tests.reliability.gait_stall_trials import STAIRCASE, stall_trial

    # [s] first stop, last, every: the flat walk's second to fifth swings, the whole climb
    walks = {"flat": (FLAT, 1.0, 3.4, 0.6 if quick else 0.1),
             "stairs": (STAIRCASE, 1.0, 8.5, 1.5 if quick else 0.2)}
    drivers = {"driver": CommandLossParams()}
    if not quick:  # the motion board's default: the last targets held for ever
        drivers["hold"] = CommandLossParams(timeout_s=0.0)
    out: dict[str, Any] = {}
    for name, driver in drivers.items():
        trials = []
        for walk, (scenario, first, last, every) in walks.items():
            for stop in np.arange(first, last, every):
                trial = stall_trial(scenario, float(stop), driver)
                trials.append(trial)
                after = trial.double_support_after_s
                log(f"stall {name} {walk} {trial.stop_s:.2f} s: lifted {trial.lifted or '-'}, "
                    f"fell {trial.fell}, both feet after "
                    f"{'never' if after is None else f'{after:.2f} s'}, "
                    f"tilt max {trial.max_tilt_deg:.1f} deg")
        key = "stall" if name == "driver" else "stall_hold"
        lifted = [t for t in trials if t.lifted]
        out[f"{key}_trials"] = len(trials)
        out[f"{key}_mid_swing"] = len(lifted)
        out[f"{key}_falls"] = sum(t.fell for t in trials)
        out[f"{key}_not_on_both_feet"] = sum(t.double_support_after_s is None for t in trials)
        standing = [t.double_support_after_s for t in trials
                    if t.double_support_after_s is not None]
        out[f"{key}_on_both_feet_max_s"] = round(max(standing), 2) if standing else None
        out[f"{key}_tilt_max_deg"] = round(max(t.max_tilt_deg for t in trials), 1)
    return out
