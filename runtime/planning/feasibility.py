"""R1-R3 for one step on one map, shared by every planner in the package.

The swing the check samples is ``runtime.swing.swing_path`` (the one the gait
executes). It is linear in its inputs for a fixed set of phases: horizontal =
start + (end - start) * blend(s), z = a(s) z0 + b(s) z1 + c(s) (max(z0, z1) + h),
with one blend for a swing that stays level (footholds within
``runtime.swing.LEVEL_TOLERANCE``, when the swing path distinguishes it) and
one for a swing that changes height. ``SwingBasis`` reads blend, a, b, c off
``swing_path`` itself and checks the identity on random poses, level and not,
so the kernels evaluate exactly that path (and refuse to run if
``swing_path`` ever stops being of this form).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from protocol.mapfile import GridMap
from runtime import swing as swing_module
from runtime.capability import NO_RULES, Capability, step_violation
from runtime.planning import feasibility_kernels as fk
from runtime.planning.catalogue import Catalogue, build_catalogue, within_reach
from runtime.planning.config import PlannerConfig
from runtime.planning.model import FootPose, Stance
from runtime.planning.step_cost import cost_vector, step_cost
from runtime.planning.terrain_kernels import block_summary, footprint_range
from runtime.swing import sample_phases, swing_path


@dataclass(frozen=True)
class SwingBasis:
    """``swing_path`` at fixed phases written as weights (see the module docstring).

    ``blend`` is [2, n]: row 0 for a level swing, row 1 for one changing height
    by ``level_tolerance`` [m] or more (the same rows when the path does not
    tell them apart).
    """

    phases: np.ndarray
    blend: np.ndarray
    level_tolerance: float
    c_start: np.ndarray
    c_end: np.ndarray
    c_top: np.ndarray

    @classmethod
    def from_swing_path(cls, samples: int) -> SwingBasis:
        """Read the weights off ``swing_path`` and verify them on random poses."""
        s = sample_phases(samples)
        zero = np.zeros(4)
        level = swing_path(zero, np.array([1.0, 0.0, 0.0, 0.0]), 0.0, s)[:, 0]
        rising = swing_path(zero, np.array([1.0, 0.0, 1.0, 0.0]), 0.0, s)[:, 0]
        tolerance = float(getattr(swing_module, "LEVEL_TOLERANCE", 0.0))
        c_top = swing_path(zero, zero, 1.0, s)[:, 2]
        c_start = swing_path(np.array([0.0, 0.0, 1.0, 0.0]), zero, 0.0, s)[:, 2] - c_top
        c_end = swing_path(zero, np.array([0.0, 0.0, 1.0, 0.0]), 0.0, s)[:, 2] - c_top
        def c(a: np.ndarray) -> np.ndarray:
            return np.ascontiguousarray(a, dtype=np.float64)
        basis = cls(c(s), c(np.stack([level, rising])), tolerance, c(c_start), c(c_end),
                    c(c_top))
        rng = np.random.default_rng(12345)
        rises = (0.0, 0.5 * tolerance, 2.0 * tolerance + 0.01, -0.03)
        for k in range(16):
            a = rng.uniform(-1.0, 1.0, 4) * np.array([1.0, 1.0, 0.1, math.pi])
            b = rng.uniform(-1.0, 1.0, 4) * np.array([1.0, 1.0, 0.1, math.pi])
            b[2] = a[2] + rises[k % len(rises)]
            apex = float(rng.uniform(0.0, 0.1))
            if np.abs(basis.evaluate(a, b, apex) - swing_path(a, b, apex, s)).max() > 1e-9:
                raise RuntimeError("runtime.swing.swing_path is no longer linear in its poses "
                                   "and apex: update runtime.planning.feasibility")
        return basis

    def evaluate(self, start: np.ndarray, end: np.ndarray, apex: float) -> np.ndarray:
        """Poses [n, 4] the basis predicts (equal to swing_path up to round-off)."""
        blend = self.blend[0 if abs(end[2] - start[2]) < self.level_tolerance else 1]
        out = np.empty((self.phases.size, 4))
        out[:, :2] = start[:2] + (end[:2] - start[:2]) * blend[:, None]
        top = max(start[2], end[2]) + apex
        out[:, 2] = self.c_start * start[2] + self.c_end * end[2] + self.c_top * top
        dyaw = (end[3] - start[3] + math.pi) % (2.0 * math.pi) - math.pi
        out[:, 3] = start[3] + dyaw * blend
        return out


BLOCK_CELLS = 8  # [cells] edge of a terrain-envelope block


class StepChecker:
    """Feasibility of steps (R1-R3) on one map with one configuration.

    Attributes:
        grid: The elevation map.
        catalogue: Primitive catalogue.
        basis: The swing path at the sampled phases.
    """

    def __init__(self, grid: GridMap, config: PlannerConfig,
                 capability: Capability | None = None) -> None:
        self.grid = grid
        self.config = config
        self.capability = capability
        # the edge check's rules; primitives beyond the capability's reach never pass it
        self.rules = capability.rules() if capability is not None else NO_RULES.copy()
        self.catalogue: Catalogue = within_reach(build_catalogue(config.catalogue), self.rules)
        # always a fresh writable C-ordered float64 copy: one kernel signature whatever the
        # map's dtype, layout or read-only flag (a map decoded from the wire is read-only)
        self.elevation = np.array(grid.elevation, dtype=np.float64, order="C")
        self.ox = float(grid.origin[0])
        self.oy = float(grid.origin[1])
        self.res = float(grid.resolution)
        feas = config.feasibility
        # terrain envelope: min / max / unknown per block, for the kernels' shortcuts
        self.blocks = block_summary(self.elevation, BLOCK_CELLS)
        self.basis = SwingBasis.from_swing_path(feas.swing_samples)
        # the footprint checked (R2, and R3's swept box around it): the sole grown by
        # the margin that covers the map's edge error
        self.half_length = 0.5 * config.foot.length + feas.footprint_margin
        self.half_width = 0.5 * config.foot.width + feas.footprint_margin
        self._offsets = (self.catalogue.for_support(False), self.catalogue.for_support(True))
        self.weights = cost_vector(config.cost, config.foot.nominal_spacing)
        # R3's apex search ends where the robot's swings do (capability swing.apex_max)
        self.h_max = (min(feas.h_max, capability.swing.apex_max) if capability is not None
                      else feas.h_max)  # [m]
        # the map, swing basis and R1-R3 scalars as the kernels take them
        # (feasibility_kernels: ``terrain`` and ``feas``, layout F_*)
        self.terrain = (self.elevation, self.blocks, self.basis.blend, self.basis.c_start,
                        self.basis.c_end, self.basis.c_top,
                        block_summary(self.elevation, fk.BODY_BLOCK_CELLS)
                        if feas.body_half_width > 0.0 else np.zeros((3, 1, 1)))
        self.feas = np.zeros(fk.FEAS_SIZE)
        self.feas[fk.F_OX], self.feas[fk.F_OY], self.feas[fk.F_RES] = self.ox, self.oy, self.res
        self.feas[fk.F_HALF_LENGTH] = self.half_length
        self.feas[fk.F_HALF_WIDTH] = self.half_width
        self.feas[fk.F_FLATNESS], self.feas[fk.F_DZ_MAX] = feas.flatness_tolerance, feas.dz_max
        self.feas[fk.F_CLEARANCE] = feas.swing_clearance
        self.feas[fk.F_SWING_TOLERANCE] = feas.swing_margin
        self.feas[fk.F_UNKNOWN_BLOCKS] = 1.0 if feas.unknown_blocks_swing else 0.0
        self.feas[fk.F_H_MIN], self.feas[fk.F_H_MAX] = feas.h_min, self.h_max
        self.feas[fk.F_DH] = feas.dh
        self.feas[fk.F_BLOCK_CELLS] = float(BLOCK_CELLS)
        self.feas[fk.F_LEVEL_TOLERANCE] = self.basis.level_tolerance
        self.feas[fk.F_BODY_HALF_WIDTH] = feas.body_half_width
        self.feas[fk.F_BODY_BACK], self.feas[fk.F_BODY_FRONT] = feas.body_back, feas.body_front
        self.feas[fk.F_BODY_HEIGHT] = feas.body_height

    def offsets(self, support_left: bool) -> np.ndarray:
        """Catalogue offsets [n, 3] of the swing foot w.r.t. the support foot."""
        return self._offsets[1 if support_left else 0]

    @staticmethod
    def place(support: np.ndarray, offset: np.ndarray) -> tuple[float, float, float]:
        """World (x, y, yaw) of a primitive ``offset`` applied to the ``support`` pose."""
        c, s = math.cos(support[3]), math.sin(support[3])
        return (support[0] + c * offset[0] - s * offset[1],
                support[1] + s * offset[0] + c * offset[1],
                support[3] + offset[2])

    def check(self, support: np.ndarray, swing: np.ndarray, x: float, y: float,
              yaw: float, support_left: bool | None = None) -> tuple[int, float, float]:
        """(code, z, apex) for moving ``swing`` to (x, y, yaw) next to ``support``.

        R1-R3, then (when ``support_left`` says which foot supports) the capability,
        then the body beside the new stance (``feasibility_kernels.body_clear``).
        """
        swing = np.ascontiguousarray(swing, dtype=np.float64)
        code, z, apex = fk.check_packed(self.terrain, self.feas, float(support[2]), swing,
                                        float(x), float(y), float(yaw))
        support = np.ascontiguousarray(support, dtype=np.float64)
        if code == fk.CODE_OK and support_left is not None and step_violation(
                support, swing, bool(support_left), float(x), float(y), float(z), float(yaw),
                self.rules) != 0:
            return fk.CODE_CAPABILITY, z, apex
        if code == fk.CODE_OK and not fk.body_clear(self.terrain, self.feas, support, float(x),
                                                    float(y), float(z), float(yaw)):
            return fk.CODE_BODY, z, apex
        return code, z, apex

    def step_cost(self, support: np.ndarray, swing: np.ndarray, support_left: bool, x: float,
                  y: float, z: float, yaw: float) -> float:
        """Cost of the step (``runtime.planning.step_cost``) from (support, swing) to the pose."""
        return float(step_cost(np.ascontiguousarray(support, dtype=np.float64),
                               np.ascontiguousarray(swing, dtype=np.float64),
                               bool(support_left), float(x), float(y), float(z), float(yaw),
                               self.weights))

    def foot_height(self, x: float, y: float, yaw: float) -> tuple[float, float]:
        """(min, max) of the cells under a sole at (x, y, yaw); NaN if any is unknown."""
        return footprint_range(self.elevation, self.ox, self.oy, self.res, float(x), float(y),
                               float(yaw), self.half_length, self.half_width)

    def swing_samples(self, start: np.ndarray, end: np.ndarray, apex: float) -> np.ndarray:
        """Sole-centre positions [n, 3] along the swing (straight from ``swing_path``)."""
        return swing_path(start, end, apex, self.basis.phases)[:, :3]

    def height_at(self, x: float, y: float) -> float:
        """Map height [m] at a point; NaN off the map or unknown."""
        ix = math.floor((x - self.ox) / self.res)
        iy = math.floor((y - self.oy) / self.res)
        ny, nx = self.elevation.shape
        if 0 <= ix < nx and 0 <= iy < ny:
            return float(self.elevation[iy, ix])
        return math.nan

    def stance_at(self, x: float, y: float, yaw: float, support: str = "left") -> Stance:
        """Start stance: feet midpoint at (x, y) facing ``yaw``, nominal spacing apart.

        Each foot's z is the highest cell under it (the sole rests on it).

        Raises:
            ValueError: naming the foot when it is off the map or on unknown cells.
        """
        half = 0.5 * self.config.foot.nominal_spacing
        feet = {}
        for side, sign in (("left", 1.0), ("right", -1.0)):
            fx = x - sign * half * math.sin(yaw)
            fy = y + sign * half * math.cos(yaw)
            if not self.grid.contains(fx, fy):
                raise ValueError(f"the {side} foot ({fx:.3f}, {fy:.3f}) is off the map")
            lo, hi = self.foot_height(fx, fy, yaw)
            if math.isnan(lo):
                raise ValueError(f"the {side} foot ({fx:.3f}, {fy:.3f}) stands on unknown cells")
            feet[side] = FootPose(fx, fy, float(hi), float(yaw))
        return Stance(left=feet["left"], right=feet["right"], support=support)
