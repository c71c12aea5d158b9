"""A*'s tight bounds: the chain of footholds over an oriented lattice, and each foot's swings.

:class:`LatticeBound` builds both tables of a map and goal (the costly part of
A*'s heuristic, ``cost_to_go.CostToGo``): the lattice's least cost over (side,
yaw bin, 2 cm cell) of the foot placed last (``lattice_kernels``), and per foot
the least cost of its own swings to the goal (``foot_bound_kernels``). The
swings themselves depend only on the catalogue, the capability and the sole,
so they are computed once and reused on every map.
"""

from __future__ import annotations

import math

import numpy as np

from runtime.capability import OK, step_violation
from runtime.planning import foot_bound_kernels, lattice_kernels
from runtime.planning.feasibility import BLOCK_CELLS, StepChecker
from runtime.planning.model import Goal
from runtime.planning.step_cost import W_STEP, W_TURN, W_TURN_REVERSAL, step_cost


class LatticeBound:
    """Exact cost to go of a relaxed problem: no R3, no other foot, turning bounded below.

    Footholds chain by catalogue primitives from the support foot (with R1 and a
    superset of R2); the backward least-cost search over (side, yaw, 2 cm cell)
    (``lattice_kernels.lattice_cost_to_go``) bounds the real cost from below and counts
    the turning a detour needs. Only for catalogues whose yaws are multiples of
    ``2 pi / YAW_BINS`` (both presets); otherwise it stays silent.

    Each lattice edge costs ``step + 2 mu |dyaw|`` (dyaw: the primitive's yaw
    offset), ``mu = min(turn, turn_reversal / (2 dyaw_max))`` with the step cost's
    weights. Why that is a lower bound: the moving foot of step k rotates by
    d_k + d_(k-1) (the yaw offsets of the last two footholds), and a step pays
    ``turn |d_k + d_(k-1)|``, or ``turn_reversal`` when the two have opposite
    signs; either is at least ``mu (|d_k| + |d_(k-1)|)``. Summed over the steps
    left that is at least ``2 mu sum |d_k| - mu dyaw_max`` (the last offset
    counted once), so the bound is the lattice cost minus ``mu dyaw_max``.
    Costs are integers of 1 / UNITS (rounded down: still lower bounds).

    The same cells also carry the per-foot bound (``feet``, :meth:`swings`,
    ``foot_bound_kernels.foot_cost_to_go``): [right, left] foot, yaw, cell.
    """

    YAW_BINS = 24
    CELL = 0.02  # [m]
    UNITS = 100  # lattice cost units per unit of step cost

    @classmethod
    def states(cls, checker: StepChecker) -> int:
        """(side, yaw, cell) states the lattice of ``checker``'s map would have."""
        block = max(1, round(cls.CELL / checker.res))
        known = np.isfinite(checker.elevation)
        rows, cols = np.flatnonzero(known.any(axis=1)), np.flatnonzero(known.any(axis=0))
        if rows.size == 0:
            return 0
        blocks = ((rows[-1] - rows[0]) // block + 1) * ((cols[-1] - cols[0]) // block + 1)
        return int(2 * cls.YAW_BINS * blocks)

    def __init__(self, checker: StepChecker, goal: Goal, yaw0: float,
                 max_states: int | None = None, probe: np.ndarray | None = None,
                 horizon: float = 0.0, margin: float = 0.0) -> None:
        """Build both tables.

        ``probe`` [k, 2] world (x, y) [m] (the start's feet) and ``horizon`` > 0 stop
        them at ``horizon`` times the start's cost to go (at least ``margin`` step
        costs past it; ``dial_kernels.costs_to_go``).
        """
        self.level: np.ndarray | None = None
        if max_states is not None and self.states(checker) > max_states:
            return  # too large to build within a plan: the heuristic does without it
        width = 2.0 * math.pi / self.YAW_BINS
        prims = np.stack([checker.offsets(False), checker.offsets(True)]).copy()
        bins = prims[:, :, 2] / width
        if np.abs(bins - np.round(bins)).max() > 1e-9:
            return
        prims[:, :, 2] = np.round(bins)
        block = max(1, round(self.CELL / checker.res))
        self.cell = block * checker.res
        # only the blocks over known cells can hold footholds (maps from depth are
        # mostly unknown): the lattice covers their bounding box
        rows, cols = np.nonzero(np.isfinite(checker.elevation))
        if rows.size == 0:
            return
        by0, bx0 = rows.min() // block, cols.min() // block
        ny, nx = rows.max() // block - by0 + 1, cols.max() // block - bx0 + 1
        self.ox = checker.ox + bx0 * self.cell
        self.oy = checker.oy + by0 * self.cell
        cvalid, lo, hi = lattice_kernels.oriented_footholds(
            checker.elevation, checker.ox, checker.oy, checker.res, block, int(by0),
            int(bx0), int(ny), int(nx), checker.half_length, checker.half_width, yaw0,
            self.YAW_BINS, checker.config.feasibility.flatness_tolerance, checker.blocks,
            BLOCK_CELLS)
        self.yaw0 = yaw0
        self.width = width
        # successor of a cell centre at yaw bin b by primitive j: offset v / cell; the
        # successor square overlaps the cells floor(v) and floor(v) + 1 on each axis
        yaws = yaw0 + np.arange(self.YAW_BINS) * width
        c, s = np.cos(yaws)[None, :, None], np.sin(yaws)[None, :, None]
        vx = (c * prims[:, None, :, 0] - s * prims[:, None, :, 1]) / self.cell
        vy = (s * prims[:, None, :, 0] + c * prims[:, None, :, 1]) / self.cell
        fx, fy = np.floor(vx).astype(np.int32), np.floor(vy).astype(np.int32)
        shifts = np.empty((*fx.shape, 4, 2), dtype=np.int32)
        for q, (ddx, ddy) in enumerate(((0, 0), (1, 0), (0, 1), (1, 1))):
            shifts[..., q, 0] = fx + ddx
            shifts[..., q, 1] = fy + ddy
        weights = checker.weights
        dyaw = np.abs(np.stack([checker.offsets(False), checker.offsets(True)])[:, :, 2])
        dyaw_max = float(dyaw.max())
        mu = (float(weights[W_TURN]) if dyaw_max <= 0.0
              else min(float(weights[W_TURN]), float(weights[W_TURN_REVERSAL]) / (2 * dyaw_max)))
        edge = weights[W_STEP] + 2.0 * mu * dyaw
        self.edge_cost = np.maximum(1, np.floor(self.UNITS * edge + 1e-9)).astype(np.int32)
        self.offset = mu * dyaw_max
        feas = checker.config.feasibility
        cells = np.zeros(0, dtype=np.int64)
        if probe is not None and horizon > 0.0:
            px = np.floor((np.asarray(probe)[:, 0] - self.ox) / self.cell).astype(np.int64)
            py = np.floor((np.asarray(probe)[:, 1] - self.oy) / self.cell).astype(np.int64)
            inside = (px >= 0) & (px < nx) & (py >= 0) & (py < ny)
            cells = (py * nx + px)[inside].astype(np.int64)
        units = int(round(margin * self.UNITS * float(weights[W_STEP])))
        self.level = lattice_kernels.lattice_cost_to_go(
            cvalid, lo, hi, self.ox, self.oy, self.cell, prims, shifts, self.YAW_BINS,
            yaw0, np.array([goal.x, goal.y, goal.radius]), feas.dz_max, self.edge_cost,
            cells, float(horizon), units)
        foot_goal = np.array([goal.x, goal.y, goal.radius + 0.5 * checker.catalogue.max_reach])
        per_foot = []
        for left in (False, True):
            turns, moves, move_overlap, move_cost, count = self._moves(
                *self.swings(checker, left), yaws)
            per_foot.append(foot_bound_kernels.foot_cost_to_go(
                cvalid, lo, hi, self.ox, self.oy, self.cell, turns, moves, move_overlap,
                move_cost, count, foot_goal, feas.dz_max, 2.0 * feas.flatness_tolerance,
                cells, float(horizon), units))
        self.feet = np.stack(per_foot)  # [right, left] foot

    def _moves(self, swings: np.ndarray, overlap: np.ndarray, cost: np.ndarray,
               yaws: np.ndarray) -> tuple[np.ndarray, ...]:
        """The swings as cell moves per yaw bin and turn, for ``foot_cost_to_go``.

        A swing from a cell centre lands at offset v / cell; from anywhere in the
        cell, in the square that overlaps cells floor(v) and floor(v) + 1 on each
        axis. Swings onto the same cell keep the cheapest, and one whose soles
        share a cell only where it is cheaper than every one whose soles do not.
        (The moves' order within a (yaw bin, turn) changes no cost to go.)
        """
        turns = np.unique(swings[:, 2]).astype(np.int32)
        turn_of = np.searchsorted(turns, swings[:, 2].astype(np.int32))
        c, s = np.cos(yaws)[:, None], np.sin(yaws)[:, None]
        vx = (c * swings[None, :, 0] - s * swings[None, :, 1]) / self.cell
        vy = (s * swings[None, :, 0] + c * swings[None, :, 1]) / self.cell
        bins, n = vx.shape
        # every (yaw bin, swing, corner of the landing square): its cell and (bin, turn)
        cx = (np.floor(vx).astype(np.int64)[:, :, None] + np.array([0, 1, 0, 1])).ravel()
        cy = (np.floor(vy).astype(np.int64)[:, :, None] + np.array([0, 0, 1, 1])).ravel()
        group = (np.arange(bins)[:, None, None] * len(turns)
                 + turn_of[None, :, None] + np.zeros(4, dtype=np.int64)).ravel()
        shared = np.broadcast_to(overlap[None, :, None], (bins, n, 4)).ravel()
        units = np.broadcast_to(cost[None, :, None], (bins, n, 4)).ravel().astype(np.int64)
        x0, y0 = int(cx.min()), int(cy.min())
        wx, wy = int(cx.max()) - x0 + 1, int(cy.max()) - y0 + 1
        key = (group * wx + (cx - x0)) * wy + (cy - y0)  # one slot per (bin, turn, cell)
        slots = bins * len(turns) * wx * wy
        apart = np.full(slots, _NO_COST, dtype=np.int64)  # cheapest with soles apart
        np.minimum.at(apart, key[~shared], units[~shared])
        sharing = np.full(slots, _NO_COST, dtype=np.int64)  # cheapest with soles sharing a cell
        np.minimum.at(sharing, key[shared], units[shared])
        kept_apart = np.flatnonzero(apart < _NO_COST)
        kept_shared = np.flatnonzero(sharing < apart)
        slot = np.concatenate([kept_apart, kept_shared])
        is_shared = np.concatenate([np.zeros(kept_apart.size, dtype=np.bool_),
                                    np.ones(kept_shared.size, dtype=np.bool_)])
        units_of = np.concatenate([apart[kept_apart], sharing[kept_shared]])
        order = np.lexsort((slot, is_shared, slot // (wx * wy)))
        slot, is_shared, units_of = slot[order], is_shared[order], units_of[order]
        entry_group = slot // (wx * wy)
        count = np.bincount(entry_group, minlength=bins * len(turns)).astype(np.int32)
        starts = np.concatenate([[0], np.cumsum(count)[:-1]])
        rank = np.arange(slot.size) - starts[entry_group]
        width = max(1, int(count.max()))
        shape = (bins, len(turns), width)
        moves = np.zeros((*shape, 2), dtype=np.int32)
        move_overlap = np.zeros(shape, dtype=np.bool_)
        move_cost = np.zeros(shape, dtype=np.int32)
        b, t = entry_group // len(turns), entry_group % len(turns)
        moves[b, t, rank, 0] = (slot // wy) % wx + x0
        moves[b, t, rank, 1] = slot % wy + y0
        move_cost[b, t, rank] = units_of
        move_overlap[b, t, rank] = is_shared
        return turns, moves, move_overlap, move_cost, count.reshape(bins, len(turns))

    @classmethod
    def swings(cls, checker: StepChecker, left: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`one_foot_swings`, once per catalogue, capability, sole and map resolution.

        They do not depend on the map, so a planner on a new map (the daemon makes
        one per goal) reuses them. Returns copies.
        """
        key = _swings_key(checker, left)
        if key not in _SWINGS:
            if len(_SWINGS) >= _SWINGS_KEPT:
                del _SWINGS[next(iter(_SWINGS))]
            _SWINGS[key] = cls.one_foot_swings(checker, left)
        return tuple(a.copy() for a in _SWINGS[key])  # type: ignore[return-value]

    @classmethod
    def one_foot_swings(cls, checker: StepChecker,
                        left: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One foot's swings: the other foot's step, then its own, in the foot's frame.

        Pairs the capability refuses whatever the heights (swing length and turn,
        a backward step after a long one, turn reversals) are left out.
        Returns (swings [n, 3] = (dx [m], dy [m], dyaw [yaw bins]), overlap [n]: the
        soles at lift-off and touch-down share a map cell, cost [n]: the units of
        the step that ends the swing). That step's cost depends only on the two
        primitives (``step_cost``: its turning, reversals, backward and sideways
        terms; the height term, >= 0, left out), rounded down.
        """
        width = 2.0 * math.pi / cls.YAW_BINS
        first, second = checker.offsets(left), checker.offsets(not left)
        origin = np.zeros(4)
        # a cell centre under both soles: each sole shrunk by half a cell diagonal intersects
        shrink = checker.res * math.sqrt(0.5) + 1e-9
        hl, hw = checker.half_length - shrink, checker.half_width - shrink
        best: dict[tuple[float, float, int], tuple[int, bool]] = {}
        for p in first:
            cp, sp = math.cos(p[2]), math.sin(p[2])
            other = np.array([p[0], p[1], 0.0, p[2]])
            for q in second:
                x, y = p[0] + cp * q[0] - sp * q[1], p[1] + sp * q[0] + cp * q[1]
                yaw = p[2] + q[2]
                if step_violation(other, origin, not left, x, y, math.nan, yaw,
                                  checker.rules) != OK:
                    continue  # the gait walks no such pair, whatever the heights
                cost = float(step_cost(other, origin, not left, x, y, 0.0, yaw,
                                       checker.weights))
                units = max(1, math.floor(cls.UNITS * cost + 1e-9))
                key = (round(x, 9), round(y, 9), round(yaw / width))
                shared = hl > 0.0 and hw > 0.0 and _boxes_meet(hl, hw, x, y, yaw)
                if key not in best or units < best[key][0]:
                    best[key] = (units, shared)
        keys = sorted(best)
        swings = np.array([[k[0], k[1], float(k[2])] for k in keys]).reshape(-1, 3)
        overlap = np.array([best[k][1] for k in keys], dtype=np.bool_)
        units_of = np.array([best[k][0] for k in keys], dtype=np.int32)
        return swings, overlap, units_of

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(level, feet, geometry) for ``lattice_kernels.lattice_cost`` and ``foot_cost``."""
        if self.level is None:
            return (np.full((2, 1, 1, 1), -1, dtype=np.int32),
                    np.full((2, 1, 1, 1), -1, dtype=np.int32), np.zeros(8))
        return self.level, self.feet, np.array([self.ox, self.oy, self.cell, self.yaw0,
                                                self.width, 1.0, 1.0 / self.UNITS, self.offset])


_NO_COST = 2**31 - 1  # no swing of that kind reaches the cell
_SWINGS: dict[bytes, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
_SWINGS_KEPT = 8  # configurations whose swings are kept


def _swings_key(checker: StepChecker, left: bool) -> bytes:
    """What one foot's swings depend on: catalogue, capability, step cost, sole, resolution."""
    parts = [np.asarray(a, dtype=np.float64).tobytes()
             for a in (checker.offsets(False), checker.offsets(True), checker.rules,
                       checker.weights)]
    scalars = np.array([checker.res, checker.half_length, checker.half_width, float(left)])
    return b"|".join([*parts, scalars.tobytes()])


def _boxes_meet(half_length: float, half_width: float, x: float, y: float,
                yaw: float) -> bool:
    """Whether a box at the origin and the same box at (x, y, yaw) intersect (separating axes)."""
    corners = np.array([[sx * half_length, sy * half_width] for sx in (-1, 1) for sy in (-1, 1)])
    c, s = math.cos(yaw), math.sin(yaw)
    moved = corners @ np.array([[c, s], [-s, c]]) + np.array([x, y])
    for axis in (np.array([1.0, 0.0]), np.array([0.0, 1.0]), np.array([c, s]), np.array([-s, c])):
        a, b = corners @ axis, moved @ axis
        if a.max() < b.min() or b.max() < a.min():
            return False
    return True


__all__ = ["LatticeBound"]
