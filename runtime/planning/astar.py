"""A* over the same catalogue and checks: the fewest-steps reference (and a planner).

States are double-support stances; two stances whose feet agree within
``position_quantum`` / ``yaw_quantum`` are the same state. Every step costs 1.
The heuristic is the larger of two admissible bounds on the remaining steps:

- planar: one step moves the feet midpoint by at most one catalogue reach;
- footholds: each step puts down one foothold within one reach and dz_max of
  the previous one, so the hop count (breadth-first over map blocks that can
  hold a foothold centre) from the support foot to the goal bounds the steps;
- the lattice (:class:`LatticeBound`): the chain of footholds over (side, yaw,
  2 cm cell), turning counted;
- per foot (:meth:`LatticeBound.swings`): each foot's own swings to the goal,
  summed over both feet. A foot changes level only by a swing whose soles at
  lift-off and touch-down share no map cell (R2 puts both footsteps within the
  flatness band of a shared cell), so never by a backward or short step: the
  chain of footholds alone would walk backward up a riser in 6 cm steps, and
  A* spent its whole budget on that walk (generated stairs-up maps, goal on a
  raised patch behind the robot).

So the first goal stance found has the fewest steps (up to the state quantum).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from scipy import ndimage

from runtime.capability import OK, step_violation
from runtime.planning import astar_kernels as ak
from runtime.planning import lattice_kernels
from runtime.planning.config import AstarParams
from runtime.planning.feasibility import BLOCK_CELLS, StepChecker
from runtime.planning.feasibility_kernels import REJECTION_SLOTS
from runtime.planning.model import Goal, Tree
from runtime.planning.rrt import GrowthOutcome
from runtime.planning.step_cost import W_STEP, W_TURN, W_TURN_REVERSAL, step_cost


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
    ``astar_kernels.foot_cost_to_go``): [right, left] foot, yaw, cell.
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
                 max_states: int | None = None) -> None:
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
        self.level = lattice_kernels.lattice_cost_to_go(
            cvalid, lo, hi, self.ox, self.oy, self.cell, prims, shifts, self.YAW_BINS,
            yaw0, np.array([goal.x, goal.y, goal.radius]), feas.dz_max, self.edge_cost)
        foot_goal = np.array([goal.x, goal.y, goal.radius + 0.5 * checker.catalogue.max_reach])
        per_foot = []
        for left in (False, True):
            turns, moves, move_overlap, move_cost, count = self._moves(
                *self.swings(checker, left), yaws)
            per_foot.append(ak.foot_cost_to_go(
                cvalid, lo, hi, self.ox, self.oy, self.cell, turns, moves, move_overlap,
                move_cost, count, foot_goal, feas.dz_max, 2.0 * feas.flatness_tolerance))
        self.feet = np.stack(per_foot)  # [right, left] foot

    def _moves(self, swings: np.ndarray, overlap: np.ndarray, cost: np.ndarray,
               yaws: np.ndarray) -> tuple[np.ndarray, ...]:
        """The swings as cell moves per yaw bin and turn, for ``foot_cost_to_go``.

        A swing from a cell centre lands at offset v / cell; from anywhere in the
        cell, in the square that overlaps cells floor(v) and floor(v) + 1 on each
        axis. Swings onto the same cell keep the cheapest, and one whose soles
        share a cell only where it is cheaper than every one whose soles do not.
        """
        turns = np.unique(swings[:, 2]).astype(np.int32)
        c, s = np.cos(yaws)[:, None], np.sin(yaws)[:, None]
        vx = (c * swings[None, :, 0] - s * swings[None, :, 1]) / self.cell
        vy = (s * swings[None, :, 0] + c * swings[None, :, 1]) / self.cell
        fx, fy = np.floor(vx).astype(np.int64), np.floor(vy).astype(np.int64)
        table: list[list[dict[tuple[int, int], list[int]]]] = [
            [{} for _ in turns] for _ in yaws]
        turn_index = {int(t): i for i, t in enumerate(turns)}
        for b in range(len(yaws)):
            for j in range(swings.shape[0]):
                cells = table[b][turn_index[int(swings[j, 2])]]
                for ddx, ddy in ((0, 0), (1, 0), (0, 1), (1, 1)):
                    # [cheapest with soles apart, cheapest with soles sharing a cell]
                    best = cells.setdefault((int(fx[b, j]) + ddx, int(fy[b, j]) + ddy),
                                            [_NO_COST, _NO_COST])
                    slot = 1 if overlap[j] else 0
                    best[slot] = min(best[slot], int(cost[j]))
        rows = [[[(d, apart, False) for d, (apart, _) in cells.items() if apart < _NO_COST]
                 + [(d, shared, True) for d, (apart, shared) in cells.items()
                    if shared < apart]
                 for cells in per_bin] for per_bin in table]
        width = max(1, max(len(r) for per_bin in rows for r in per_bin))
        shape = (len(yaws), len(turns), width)
        moves = np.zeros((*shape, 2), dtype=np.int32)
        move_overlap = np.zeros(shape, dtype=np.bool_)
        move_cost = np.zeros(shape, dtype=np.int32)
        count = np.zeros(shape[:2], dtype=np.int32)
        for b, per_bin in enumerate(rows):
            for t, entries in enumerate(per_bin):
                count[b, t] = len(entries)
                for m, (d, units, shared) in enumerate(entries):
                    moves[b, t, m] = d
                    move_cost[b, t, m] = units
                    move_overlap[b, t, m] = shared
        return turns, moves, move_overlap, move_cost, count

    @classmethod
    def swings(cls, checker: StepChecker, left: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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
                 lattice: bool = True) -> None:
        self.goal = goal
        self.reach = checker.catalogue.max_reach
        self.unit = float(checker.weights[W_STEP])  # the cheapest step
        self.hops = FootholdBound(checker, goal)
        self.lattice = LatticeBound(checker, goal, yaw0,
                                    checker.config.astar.lattice_max_states if lattice else 0)
        self.level, self.feet, self.lattice_geometry = self.lattice.arrays()
        self.hops_geometry = np.array([self.hops.ox, self.hops.oy, self.hops.size])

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
                             float(dist), self.goal_array, self.reach, self.unit, self.hops.hops,
                             self.hops_geometry, self.level, self.feet, self.lattice_geometry)
        return None if cost < 0.0 else float(cost)

    @property
    def goal_array(self) -> np.ndarray:
        """(x, y, radius) of the goal."""
        return np.array([self.goal.x, self.goal.y, self.goal.radius])


class SearchState:
    """The heap and state table of one A* search (grown on demand, resumable)."""

    def __init__(self, count: int, heap_capacity: int = 4096, table_size: int = 8192) -> None:
        self.heap = (np.empty(heap_capacity), np.empty(heap_capacity),
                     np.empty(heap_capacity, dtype=np.int64))
        self.table = self._table(table_size)
        self.counters = np.array([count, 0, 0, 0, 0], dtype=np.int64)

    @staticmethod
    def _table(size: int) -> tuple[np.ndarray, ...]:
        return (np.zeros((size, 7), dtype=np.int64), np.full(size, -1, dtype=np.int64),
                np.zeros(size), np.zeros(size, dtype=np.bool_))

    def ensure_heap(self, entries: int) -> None:
        """Room for ``entries`` heap entries."""
        if entries > self.heap[0].shape[0]:
            size = 2 * max(self.heap[0].shape[0], entries)
            f, g, v = (np.concatenate([a, np.empty(size - a.shape[0], dtype=a.dtype)])
                       for a in self.heap)
            self.heap = (f, g, v)

    def make_room(self, tree: Tree, n_children: int) -> None:
        """Grow whatever cannot take one more expansion's ``n_children``."""
        c = self.counters
        while c[ak.C_COUNT] + n_children > tree.capacity:
            tree.reserve(2 * tree.capacity)
        self.ensure_heap(int(c[ak.C_HEAP]) + n_children)
        if 2 * (c[ak.C_USED] + n_children) > self.table[0].shape[0]:
            size = self.table[0].shape[0]
            while 2 * (c[ak.C_USED] + n_children) > size:
                size *= 2
            bigger = self._table(size)
            ak.table_rehash(self.table, bigger)
            self.table = bigger


SEARCH_CHUNK = 256  # [expansions] between checks of the wall-clock cap


def search(checker: StepChecker, tree: Tree, goal: Goal, params: AstarParams, *,
           heuristic: CostToGo | None = None, weight: float = 1.0, bound: float | None = None,
           max_expansions: int | None = None, deadline: float | None = None,
           clock: Callable[[], float] | None = None,
           state: SearchState | None = None, keep_closed: bool = False) -> GrowthOutcome:
    """Expand ``tree`` (rooted at the start; every vertex an open state) by (weighted) A*.

    Args:
        checker: R1-R3 on the map.
        tree: Tree holding the start stance (or a replanning subtree).
        goal: Goal region.
        params: Expansion limit and state quantum.
        heuristic: Cost to go (built here when None).
        weight: f = g + weight * h; 1 is optimal, more is faster and at most
            ``weight`` times costlier.
        bound: Only look for plans cheaper than this (prunes g + h >= bound).
        max_expansions: Expansion limit (default ``params.max_expansions``).
        deadline: Give up (timed_out) once ``clock()`` passes it: a safety cap,
            checked every :data:`SEARCH_CHUNK` expansions.
        clock: Time source [s].
        state: The heap and state table of an earlier pass over the same ``tree``
            (``SearchState(tree.count)`` for a first pass that a later one
            continues): a later pass reopens every state it saw
            (``astar_kernels.reopen``) instead of starting over.
        keep_closed: With ``state``: go on from the earlier passes' open and
            inconsistent states and leave the ones they expanded closed (ARA*),
            instead of reopening every state seen (restarting weighted A*).
            This pass then keeps the states it closes and reaches more cheaply
            for the next one.
    """
    if heuristic is None:
        heuristic = CostToGo(checker, goal, yaw0=float(tree.support[0, 3]))
    limit = params.max_expansions if max_expansions is None else max_expansions
    rejections = np.zeros(REJECTION_SLOTS, dtype=np.int64)
    quantum = np.array([params.position_quantum, params.yaw_quantum])
    cap = math.inf if bound is None else float(bound)
    goal_arr = heuristic.goal_array
    n_children = len(checker.catalogue)
    if state is None or state.counters[ak.C_USED] == 0:
        state = state if state is not None else SearchState(tree.count)
        state.counters[ak.C_COUNT] = tree.count
        state.make_room(tree, tree.count)
        ak.open_roots(tree.arrays(), state.heap, state.table, state.counters, goal_arr,
                      heuristic.reach, heuristic.hops.hops, heuristic.hops_geometry,
                      heuristic.level, heuristic.feet, heuristic.lattice_geometry, weight, cap,
                      quantum, heuristic.unit)
    else:
        state.ensure_heap(int(state.counters[ak.C_USED]))
        ak.reopen(tree.arrays(), state.heap, state.table, state.counters, goal_arr,
                  heuristic.reach, heuristic.hops.hops, heuristic.hops_geometry, heuristic.level,
                  heuristic.feet, heuristic.lattice_geometry, weight, cap, heuristic.unit,
                  keep_closed)
    first = int(state.counters[ak.C_EXPANSIONS])  # this pass counts from here
    limit += first
    timed = deadline is not None and clock is not None
    while True:
        done = int(state.counters[ak.C_EXPANSIONS])
        stop = min(limit, done + SEARCH_CHUNK) if timed else limit
        status, vertex = ak.expand(
            checker.terrain, checker.feas, checker.offsets(False), checker.offsets(True), goal_arr,
            heuristic.reach, heuristic.hops.hops, heuristic.hops_geometry, heuristic.level,
            heuristic.feet, heuristic.lattice_geometry, float(weight), cap, quantum, int(stop),
            checker.weights, checker.rules, tree.arrays(), state.heap, state.table, state.counters,
            rejections, keep_closed)
        tree.count = int(state.counters[ak.C_COUNT])
        total = int(state.counters[ak.C_EXPANSIONS])
        expansions = total - first
        if status == ak.SEARCH_FULL:
            state.make_room(tree, n_children)
            continue
        if status == ak.SEARCH_LIMIT and total < limit:  # a chunk ended
            if clock() > deadline:  # type: ignore[misc,operator]
                return GrowthOutcome(-1, expansions, rejections, timed_out=True)
            continue
        # with weight 1 the smallest f still open bounds every plan not yet found
        lower = (float(state.heap[0][0]) if status == ak.SEARCH_LIMIT and weight <= 1.0
                 and state.counters[ak.C_HEAP] > 0 else 0.0)
        # no open state left; but states reached more cheaply after their expansion (ARA*)
        # wait for the next pass, which may still find a cheaper plan through them
        exhausted = (status == ak.SEARCH_EXHAUSTED
                     and state.counters[ak.C_INCONSISTENT] == 0)
        return GrowthOutcome(vertex, expansions, rejections, exhausted=exhausted,
                             lower_bound=lower)
