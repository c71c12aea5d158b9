"""A*'s cost to go: the largest of admissible bounds on the cost left from a stance.

- planar: one step moves the feet midpoint by at most one catalogue reach;
- footholds (:class:`FootholdBound`): each step puts down one foothold within
  one reach and dz_max of the previous one, so the hop count (breadth-first
  over map blocks that can hold a foothold centre) from the support foot to
  the goal bounds the steps;
- the lattice and per foot (``lattice_bound.LatticeBound``): the chain of
  footholds over (side, yaw, 2 cm cell), turning counted, and each foot's own
  swings to the goal, summed over both feet (a foot changes level only by a
  swing whose soles share no map cell).

:class:`CostToGo` holds their tables for one map, goal and yaw lattice origin;
the compiled search reads them through ``astar_kernels.cost_to_go``.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from runtime.planning import astar_kernels as ak
from runtime.planning import lattice_kernels
from runtime.planning.feasibility import StepChecker
from runtime.planning.lattice_bound import LatticeBound
from runtime.planning.model import Goal
from runtime.planning.step_cost import W_STEP


def foothold_cells(checker: StepChecker) -> tuple[np.ndarray, float]:
    """Map cells that may hold a foothold centre, and the erosion radius rho [m].

    A foot centred anywhere in a cell covers every cell whose centre is within
    rho of that cell's centre: if those are unknown or differ by more than the
    R2 band, no foothold centre lies in the cell (a superset of the real ones).
    """
    res = checker.res
    elevation = checker.elevation
    tolerance = checker.config.feasibility.flatness_tolerance
    rho = checker.half_width - res * math.sqrt(0.5)
    r_cells = max(0, math.floor(rho / res))
    yy, xx = np.mgrid[-r_cells:r_cells + 1, -r_cells:r_cells + 1]
    disk = (xx * xx + yy * yy) * res * res <= rho * rho + 1e-12
    unknown = ~np.isfinite(elevation)
    hi = ndimage.maximum_filter(np.where(unknown, np.inf, elevation), footprint=disk,
                                mode="constant", cval=np.inf)
    lo = ndimage.minimum_filter(np.where(unknown, -np.inf, elevation), footprint=disk,
                                mode="constant", cval=-np.inf)
    valid = np.isfinite(hi) & np.isfinite(lo) & (hi - lo <= 2.0 * tolerance + 1e-9)
    return valid, rho


def coarse_cells(elevation: np.ndarray, valid: np.ndarray,
                 block: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Blocks of ``block`` cells: any valid cell, and the height interval of the valid ones."""
    ny, nx = elevation.shape
    b = block
    nby, nbx = -(-ny // b), -(-nx // b)
    pad_valid = np.zeros((nby * b, nbx * b), dtype=bool)
    pad_valid[:ny, :nx] = valid
    pad_z = np.zeros((nby * b, nbx * b))
    pad_z[:ny, :nx] = np.where(valid, elevation, 0.0)
    tiles_valid = pad_valid.reshape(nby, b, nbx, b)
    tiles_z = pad_z.reshape(nby, b, nbx, b)
    lo = np.where(tiles_valid, tiles_z, np.inf).min(axis=(1, 3))
    hi = np.where(tiles_valid, tiles_z, -np.inf).max(axis=(1, 3))
    return np.asarray(tiles_valid.any(axis=(1, 3))), lo, hi



NO_NODE = -2  # block that cannot hold a foothold centre
UNREACHABLE = -1  # block whose footholds cannot chain to the goal


class FootholdBound:
    """Hop lower bound on the steps left, per map block (see the module docstring)."""

    def __init__(self, checker: StepChecker, goal: Goal) -> None:
        res = checker.res
        elevation = checker.elevation
        feas = checker.config.feasibility
        valid, rho = foothold_cells(checker)
        # blocks no wider than the invalid band around a height edge (2 rho), so a
        # block never holds footholds of two levels that the band separates
        self.block = max(1, min(8, math.floor(2.0 * rho / res)))
        b = self.block
        nby, nbx = -(-elevation.shape[0] // b), -(-elevation.shape[1] // b)
        has, node_lo, node_hi = coarse_cells(elevation, valid, b)
        by, bx = np.nonzero(has)
        size = b * res
        cx = checker.ox + (bx + 0.5) * size
        cy = checker.oy + (by + 0.5) * size
        diag = size * math.sqrt(2.0)
        reach = checker.catalogue.max_reach
        # the last foothold is within reach / 2 of the midpoint, so within r + reach / 2
        near_goal = np.hypot(cx - goal.x, cy - goal.y) <= goal.radius + 0.5 * reach + 0.5 * diag
        hops = lattice_kernels.foothold_hops(node_lo[by, bx], node_hi[by, bx], cx, cy,
                                     np.nonzero(near_goal)[0].astype(np.int64), reach + diag,
                                     feas.dz_max)
        self.hops = np.full((nby, nbx), NO_NODE, dtype=np.int64)
        self.hops[by, bx] = np.where(hops >= 0, hops, UNREACHABLE)
        self.ox, self.oy, self.size = checker.ox, checker.oy, size

    def steps(self, x: float, y: float) -> int | None:
        """Lower bound on the steps once the support foot is at (x, y).

        None when no foothold chain links (x, y) to the goal (no plan from there);
        0 where the bound knows nothing (off the blocks).
        """
        bx = math.floor((x - self.ox) / self.size)
        by = math.floor((y - self.oy) / self.size)
        ny, nx = self.hops.shape
        if 0 <= bx < nx and 0 <= by < ny:
            hops = int(self.hops[by, bx])
            if hops == UNREACHABLE:
                return None
            return max(0, hops)
        return 0


class CostToGo:
    """Admissible cost to go for a stance: the largest of the module docstring's bounds.

    Built once per map, goal and yaw lattice origin; A* passes share it. The
    lattice and the per-foot bound are the tight part (they count the turns a
    detour needs, and the per-foot one the long swings a climb needs) and the
    costly one to build (``lattice=False`` leaves both out).
    """

    def __init__(self, checker: StepChecker, goal: Goal, yaw0: float,
                 lattice: bool = True, start: np.ndarray | None = None) -> None:
        """Build the tables for ``goal``.

        With ``astar.lattice_horizon`` and ``start`` (the feet's world (x, y) [m],
        [k, 2]) the lattice's tables reach only as far as the search looks.
        """
        self.goal = goal
        self.reach = checker.catalogue.max_reach
        self.unit = float(checker.weights[W_STEP])  # the cheapest step
        self.hops = FootholdBound(checker, goal)
        params = checker.config.astar
        self.lattice = LatticeBound(checker, goal, yaw0,
                                    params.lattice_max_states if lattice else 0, start,
                                    params.lattice_horizon, params.lattice_margin)
        self.level, self.feet, self.lattice_geometry = self.lattice.arrays()
        self.hops_geometry = np.array([self.hops.ox, self.hops.oy, self.hops.size])
        # the tables as the compiled search reads them (astar_kernels: ``bounds``)
        self.bounds = (self.goal_array, self.hops.hops, self.hops_geometry, self.level, self.feet,
                       self.lattice_geometry, np.array([self.reach, self.unit]))

    def __call__(self, support: np.ndarray, support_left: bool, dist: float,
                 other: np.ndarray | None = None) -> float | None:
        """Lower bound on the cost left; None when no plan exists from this stance.

        ``other``: the pose of the other foot (the one that moves next); without
        it the per-foot bound counts the support foot's swings alone.
        """
        if other is None:
            other = np.array([math.nan, math.nan, math.nan, math.nan])
        cost = ak.cost_to_go(float(support[0]), float(support[1]), float(support[3]),
                             bool(support_left), np.asarray(other, dtype=np.float64),
                             float(dist), self.bounds)
        return None if cost < 0.0 else float(cost)

    @property
    def goal_array(self) -> np.ndarray:
        """(x, y, radius) of the goal."""
        return np.array([self.goal.x, self.goal.y, self.goal.radius])


__all__ = ["NO_NODE", "UNREACHABLE", "CostToGo", "FootholdBound",
           "coarse_cells", "foothold_cells"]
