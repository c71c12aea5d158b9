import numpy as np
import pytest

from runtime.gait.plan import FootstepPlan, plan_from_steps


def stairs_plan(riser: float = 0.04, step: float = 0.10, width: float = 0.11,
                apex: float = 0.02) -> FootstepPlan:
    """Six steps: two on the floor, up one riser on staggered lanes, then stop."""
    half = width / 2
    steps = [("left", (step, half, 0.0, 0.0)), ("right", (2 * step, -half, 0.0, 0.0)),
             ("left", (3 * step, half, riser, 0.0)), ("right", (4 * step, -half, riser, 0.0)),
             ("left", (5 * step, half, riser, 0.0)), ("right", (5 * step, -half, riser, 0.0))]
    return plan_from_steps((0.0, half, 0.0, 0.0), (0.0, -half, 0.0, 0.0), steps, apex=apex)


def flat_plan(n: int = 10, step: float = 0.05, width: float = 0.11,
              yaw_step: float = 0.0) -> FootstepPlan:
    half = width / 2
    steps = []
    for i in range(n):
        side = "left" if i % 2 == 0 else "right"
        x = step * min(i + 1, n - 1)
        steps.append((side, (x, half if side == "left" else -half, 0.0, yaw_step * i)))
    return plan_from_steps((0.0, half, 0.0, 0.0), (0.0, -half, 0.0, 0.0), steps, apex=0.02)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(7)
