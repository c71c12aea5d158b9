"""The primitive catalogue U (thesis eq. 3.2 and the stair-capable default).

A primitive is the pose (dx, dy, dyaw) of the LEFT foot in the frame of the
RIGHT support foot; the right foot w.r.t. the left support is its mirror
(dx, -dy, -dyaw).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from runtime.planning.config import CatalogueParams

THESIS_X = (-0.06, 0.0, 0.06, 0.08, 0.10)  # [m] eq. 3.2
THESIS_Y = (0.11, 0.12)  # [m]
THESIS_YAW = (0.0, math.pi / 12.0)  # [rad]


@dataclass(frozen=True)
class Catalogue:
    """Primitive offsets, one row each: (dx [m], dy [m], dyaw [rad]) for a left swing."""

    name: str
    offsets: np.ndarray  # [n, 3]

    def __len__(self) -> int:
        return int(self.offsets.shape[0])

    def for_support(self, support_is_left: bool) -> np.ndarray:
        """Offsets of the swing foot w.r.t. the given support foot ([n, 3])."""
        if support_is_left:
            mirrored = self.offsets.copy()
            mirrored[:, 1] *= -1.0
            mirrored[:, 2] *= -1.0
            return mirrored
        return self.offsets

    @property
    def max_reach(self) -> float:
        """Largest planar distance [m] of a primitive from its support foot."""
        return float(np.hypot(self.offsets[:, 0], self.offsets[:, 1]).max())


def _grid(name: str, xs: tuple[float, ...], ys: tuple[float, ...],
          yaws: tuple[float, ...]) -> Catalogue:
    rows = [(x, y, t) for x, y, t in itertools.product(sorted(set(xs)), sorted(set(ys)),
                                                          sorted(set(yaws)))]
    return Catalogue(name=name, offsets=np.array(rows, dtype=np.float64))


def default_forward_steps(long_step: float) -> tuple[float, ...]:
    """Forward offsets of the default preset: the thesis' plus two longer ones up to ``long_step``.

    Crossing a riser needs foot centres at least one sole length (plus toe
    clearance on both sides) apart, beyond the thesis' 10 cm.
    """
    longest = max(THESIS_X)
    return (*THESIS_X, round(0.5 * (longest + long_step), 6), float(long_step))


LONG_STEP_Y = (min(THESIS_Y),)  # [m] lateral offset of the default's long steps
LONG_STEP_YAW = (0.0,)  # [rad] the default's long steps go straight


def build_catalogue(params: CatalogueParams) -> Catalogue:
    """The catalogue named by ``params.preset``.

    ``default``: eq. 3.2 plus one long forward step, ``long_step``, only straight
    (yaw 0) and at the narrower lateral offset (0.11 m). The catalogue is the
    robot's capability (Ch. 3.3.1): in the simulated NAO's primitive sweep
    (``python -m robot_sim.closed_loop --sweep-primitives``) every eq. 3.2
    primitive walked within the gait criteria, while the longer ones with 0.12 m
    lateral offset or a 15 deg turn fell or tilted beyond 10 deg, and the
    intermediate 0.135 m step (which crosses no riser) landed 1.3 cm off in a
    step-to. The straight 0.17 m step is kept because nothing shorter crosses a
    full-width riser (ordinary stairs), though even it is marginal in that sweep.
    """
    if params.preset == "thesis":
        return _grid("thesis", THESIS_X, THESIS_Y, THESIS_YAW)
    if params.preset == "default":
        thesis = _grid("default", THESIS_X, THESIS_Y, THESIS_YAW)
        long_steps = _grid("default", (float(params.long_step),), LONG_STEP_Y, LONG_STEP_YAW)
        return Catalogue(name="default",
                         offsets=np.vstack([thesis.offsets, long_steps.offsets]))
    return _grid("custom", params.x, params.y, params.yaw)
