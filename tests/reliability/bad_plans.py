"""Plans the robot must refuse, made from a good plan of the shipped planner.

What a broken or hostile planner could send: a step too high, one out of the
capability's reach, feet crossing, a start that is not where the feet are, a
swing or timing the gait does not execute, and, written at the msgpack level
because the encoder refuses them, a NaN and 10^4 footsteps.
"""

from __future__ import annotations

import dataclasses
import math

import msgpack
import numpy as np

from protocol import FootstepPlan, encode
from protocol.plan_json import plan_from_document
from protocol.scenario import parse_scenario
from runtime.planning.config import load_planning
from runtime.planning.model import FootPose, Goal, Stance
from runtime.planning.plan_message import result_document
from runtime.planning.planner import Planner

FLAT = parse_scenario({"name": "flat", "robot": {"start": [0, 0, 0]},
                       "goal": {"position": [0.6, 0.0]}, "map": {"source": "ground-truth"},
                       "patch": [{"center": [1.5, 0.0], "size": [0.3, 0.3], "height": 0.02}]})


def plan_from(left: np.ndarray, right: np.ndarray, target: tuple[float, float] = (0.6, 0.0),
              plan_id: str = "good") -> FootstepPlan:
    """A plan of the shipped planner on a flat floor from where the gait daemon's feet are."""
    setup = load_planning("config/planner.toml", ["feasibility.flatness_tolerance=0.0"])
    planner = Planner(FLAT.rasterise(), setup.config, setup.capability)
    start = Stance(FootPose(*map(float, left)), FootPose(*map(float, right)), support="left")
    result = planner.plan(start, Goal(target[0], target[1], 0.1), seed=3)
    if not result.ok:
        raise RuntimeError(f"no plan to {target}: {result.reason}")
    return plan_from_document(result_document(result, setup.config.foot), plan_id=plan_id)


def infeasible_plans(good: FootstepPlan, tag: str = "") -> dict[str, bytes]:
    """Encoded plans the robot must refuse, by what is wrong with them (ids end in ``tag``)."""
    def with_step(plan_id: str, index: int, **changes) -> FootstepPlan:
        steps = list(good.footsteps)
        steps[index] = dataclasses.replace(steps[index], **changes)
        return dataclasses.replace(good, plan_id=plan_id, footsteps=steps)

    first = good.footsteps[0]
    start = good.start
    moved_start = dataclasses.replace(start, left=dataclasses.replace(start.left,
                                                                      x=start.left.x + 0.05))
    out = {
        "step too high": encode(with_step(f"bad-high{tag}", 0, z=0.08, swing=np.zeros((0, 3)))),
        "outside the capability (reach)": encode(with_step(
            f"bad-reach{tag}", 0, x=first.x + 0.4, swing=np.zeros((0, 3)))),
        "feet crossing": encode(with_step(
            f"bad-crossing{tag}", 0, y=-0.12 if str(first.side) == "left" else 0.12,
            swing=np.zeros((0, 3)))),
        "discontinuous start": encode(dataclasses.replace(good, plan_id=f"bad-start{tag}",
                                                          start=moved_start)),
        "swing not the gait's": encode(with_step(f"bad-swing{tag}", 0,
                                                 swing_height=first.swing_height + 0.02)),
        "timing not the gait's": encode(dataclasses.replace(good, plan_id=f"bad-timing{tag}",
                                                            t_ss=0.5, t_s=0.68)),
    }
    # what encode() itself refuses, written at the msgpack level as a broken planner would
    tree = msgpack.unpackb(encode(good), raw=False)
    tree["body"]["plan_id"] = f"bad-nan{tag}"
    tree["body"]["footsteps"][0]["x"] = math.nan
    out["NaN"] = msgpack.packb(tree, use_bin_type=True)
    tree = msgpack.unpackb(encode(good), raw=False)
    tree["body"]["plan_id"] = f"bad-10k{tag}"
    tree["body"]["footsteps"] = tree["body"]["footsteps"][:1] * 10_000
    out["10^4 footsteps"] = msgpack.packb(tree, use_bin_type=True)
    return out
