"""The cost of one step beyond counting it: what makes a plan one a person would walk.

Every step costs ``step`` (1: the unit), plus what the walker feels:

- ``turn`` per radian the moving foot rotates;
- ``turn_reversal`` when the step turns the other way than the step before (the
  feet splay one way, then the other: the zig-zag of raw RRT plans);
- ``reversal`` when the step goes backward after a forward one or forward
  after a backward one;
- ``backward`` per metre the foot lands behind the support foot;
- ``lateral`` per metre the foot lands wider or narrower than the nominal
  spacing;
- ``height`` per metre the moving foot rises or drops.

A step is judged from the stance it starts in (support foot, swing foot) and
where the swing foot lands, so the previous step is the support foot's pose
relative to the swing foot: both A* and the RRT see it in their states. Every
extra term is >= 0, so a step costs at least ``step`` and steps-to-go times
``step`` stays an admissible A* heuristic.

:func:`step_cost` is compiled (the searches call it per candidate step); the
weights travel as a float64 array (:func:`cost_vector`, layout ``W_*``).
"""

from __future__ import annotations

import math

import numpy as np

from runtime.angles import wrap_angle
from runtime.jit import njit
from runtime.planning.config import CostParams

W_STEP, W_TURN, W_TURN_REVERSAL, W_REVERSAL, W_BACKWARD, W_LATERAL, W_HEIGHT = range(7)
W_NOMINAL_SPACING = 7  # [m] the lateral offset that costs nothing
W_SIZE = 8

DIRECTION_EPS = 0.005  # [m] forward offsets within this of 0 are steps in place
TURN_EPS = 1e-3  # [rad] yaw offsets within this of 0 are straight


def cost_vector(params: CostParams, nominal_spacing: float) -> np.ndarray:
    """The weights of ``params`` packed for :func:`step_cost`."""
    out = np.zeros(W_SIZE)
    out[W_STEP] = params.step
    out[W_TURN] = params.turn
    out[W_TURN_REVERSAL] = params.turn_reversal
    out[W_REVERSAL] = params.reversal
    out[W_BACKWARD] = params.backward
    out[W_LATERAL] = params.lateral
    out[W_HEIGHT] = params.height
    out[W_NOMINAL_SPACING] = nominal_spacing
    return out


@njit
def relative_pose(base: np.ndarray, x: float, y: float, yaw: float,
                  mirror: bool) -> tuple[float, float, float]:
    """(forward, lateral, yaw) of (x, y, yaw) in the frame of ``base``; mirrored for a right foot.

    The left-foot convention of the catalogue: a left foot lands at positive
    lateral offsets of the right one; ``mirror`` flips lateral and yaw so a
    right foot relative to a left one reads the same.
    """
    c = math.cos(base[3])
    s = math.sin(base[3])
    dx = x - base[0]
    dy = y - base[1]
    forward = c * dx + s * dy
    lateral = -s * dx + c * dy
    turn = wrap_angle(yaw - base[3])
    if mirror:
        return forward, -lateral, -turn
    return forward, lateral, turn


@njit
def step_cost(support: np.ndarray, swing: np.ndarray, support_left: bool, x: float, y: float,
              z: float, yaw: float, weights: np.ndarray) -> float:
    """Cost of moving ``swing`` to (x, y, z, yaw) beside ``support`` (see the module docstring).

    ``support_left``: the support is the left foot (the right foot moves).
    """
    forward, lateral, _ = relative_pose(support, x, y, yaw, support_left)
    # the previous step put the support foot where it is, relative to the swing foot
    prev_forward, _, _ = relative_pose(swing, support[0], support[1], support[3],
                                       not support_left)
    cost = weights[W_STEP]
    cost += weights[W_TURN] * abs(wrap_angle(yaw - swing[3]))
    cost += weights[W_BACKWARD] * max(0.0, -forward)
    cost += weights[W_LATERAL] * abs(lateral - weights[W_NOMINAL_SPACING])
    cost += weights[W_HEIGHT] * abs(z - swing[2])
    if ((prev_forward > DIRECTION_EPS and forward < -DIRECTION_EPS)
            or (prev_forward < -DIRECTION_EPS and forward > DIRECTION_EPS)):
        cost += weights[W_REVERSAL]
    turn_before = wrap_angle(support[3] - swing[3])  # world yaw: + counter-clockwise
    turn_now = wrap_angle(yaw - support[3])
    if ((turn_before > TURN_EPS and turn_now < -TURN_EPS)
            or (turn_before < -TURN_EPS and turn_now > TURN_EPS)):
        cost += weights[W_TURN_REVERSAL]
    return cost
