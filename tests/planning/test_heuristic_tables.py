"""The heuristic's tables: Dial's search gives the least costs, and the per-foot moves are exact.

``dial_kernels.costs_to_go`` runs on padded flat copies and leaves out dominated
moves; here its costs are checked against scipy's Dijkstra on the explicit graph
of the same moves (an independent solver), duplicates and all. The per-foot move
table (``LatticeBound._moves``, vectorised) is checked against the rule it
implements, written out cell by cell.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from planning_helpers import load
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from runtime.planning.config import load_planning
from runtime.planning.dial_kernels import UNSEEN, costs_to_go
from runtime.planning.lattice_bound import LatticeBound
from runtime.planning.planner import Planner

NO_STATE = UNSEEN - 1


def _random_problem(rng: np.random.Generator, layers: int = 3, bins: int = 2, ny: int = 9,
                    nx: int = 11, per_layer: int = 14) -> tuple:
    """A layered grid with holes, random moves (repeated ones among them) and heights."""
    dist = np.full((layers, ny, nx), UNSEEN, dtype=np.int32)
    dist[rng.random((layers, ny, nx)) < 0.15] = NO_STATE
    lo = rng.uniform(0.0, 0.05, (bins, ny, nx))
    hi = lo + rng.uniform(0.0, 0.02, (bins, ny, nx))
    layer_yaw = np.arange(layers, dtype=np.int64) % bins
    first = np.arange(layers + 1, dtype=np.int64) * per_layer
    n = layers * per_layer
    move_layer = rng.integers(0, layers, n).astype(np.int64)
    move_shift = rng.integers(-3, 4, (n, 2)).astype(np.int64)
    move_cost = rng.integers(1, 9, n).astype(np.int64)
    move_rise = rng.choice([0.01, 0.03], n)
    # duplicates: the same move again, dearer, cheaper or allowing another rise
    for i in range(0, n - 1, 3):
        move_layer[i + 1], move_shift[i + 1] = move_layer[i], move_shift[i]
    open_states = np.flatnonzero(dist.ravel() == UNSEEN)
    seeds = rng.choice(open_states, 3, replace=False).astype(np.int64)
    dist.ravel()[seeds] = rng.integers(0, 5, 3)
    return dist, seeds, lo, hi, layer_yaw, first, move_layer, move_shift, move_cost, move_rise


def _dijkstra(dist, seeds, lo, hi, layer_yaw, first, move_layer, move_shift, move_cost,
              move_rise) -> np.ndarray:
    """The least costs by scipy's Dijkstra over every edge A -> B the moves define."""
    layers, ny, nx = dist.shape
    plane = ny * nx
    rows, cols, weights = [], [], []
    for b in range(layers):
        for iy in range(ny):
            for ix in range(nx):
                if dist[b, iy, ix] < UNSEEN:
                    continue
                for i in range(first[b], first[b + 1]):
                    a, ay, ax = move_layer[i], iy - move_shift[i, 1], ix - move_shift[i, 0]
                    if not (0 <= ay < ny and 0 <= ax < nx) or dist[a, ay, ax] < UNSEEN:
                        continue
                    yb, ya = layer_yaw[b], layer_yaw[a]
                    rise = move_rise[i] + 1e-9
                    if (lo[yb, iy, ix] - hi[ya, ay, ax] > rise
                            or lo[ya, ay, ax] - hi[yb, iy, ix] > rise):
                        continue
                    # the search runs backwards: from B (nearer the goal) to A
                    rows.append(b * plane + iy * nx + ix)
                    cols.append(a * plane + ay * nx + ax)
                    weights.append(float(move_cost[i]))
    source = layers * plane  # one source, linked to each seed at its cost (+1: no 0 edges)
    rows += [source] * len(seeds)
    cols += list(seeds)
    weights += [float(dist.ravel()[s]) + 1.0 for s in seeds]
    # parallel edges: keep the cheapest (a sparse matrix would sum them)
    best: dict[tuple[int, int], float] = {}
    for r, c, w in zip(rows, cols, weights, strict=True):
        best[(r, c)] = min(w, best.get((r, c), math.inf))
    keys = list(best)
    graph = coo_matrix(([best[k] for k in keys], ([k[0] for k in keys], [k[1] for k in keys])),
                       shape=(source + 1, source + 1)).tocsr()
    reached = dijkstra(graph, indices=source)[:source] - 1.0
    out = dist.copy().ravel()
    for s in range(source):
        if out[s] >= UNSEEN:
            out[s] = UNSEEN if not np.isfinite(reached[s]) else int(round(reached[s]))
    return out.reshape(dist.shape)


@pytest.mark.parametrize("seed", range(6))
def test_dial_gives_the_least_costs_of_a_plain_dijkstra(seed):
    problem = _random_problem(np.random.default_rng(seed))
    expected = _dijkstra(*problem)
    dist = problem[0].copy()
    costs_to_go(dist, *problem[1:], NO_PROBE, 0.0, 0)
    assert np.array_equal(dist, expected)
    assert (dist >= 0).sum() > len(problem[1])  # the search went beyond its seeds


NO_PROBE = np.zeros(0, dtype=np.int64)


@pytest.mark.parametrize("seed", range(6))
def test_a_horizon_keeps_the_costs_within_it_and_bounds_the_rest_from_below(seed):
    rng = np.random.default_rng(100 + seed)
    problem = _random_problem(rng, ny=15, nx=17)
    full = problem[0].copy()
    costs_to_go(full, *problem[1:], NO_PROBE, 0.0, 0)
    reached = np.flatnonzero(full.ravel() > 0)
    probe = np.array([reached[np.argsort(full.ravel()[reached])[len(reached) // 4]]])
    c = int(full.ravel()[probe[0]])  # the probe's (the start's) cost to go
    ratio, margin = 1.5, 3
    horizon = max(math.ceil(ratio * c), c + margin)
    assert horizon < full.max()  # some states lie beyond it: the search stops early
    cut = problem[0].copy()
    costs_to_go(cut, *problem[1:], probe, ratio, margin)
    within = (full >= 0) & (full <= horizon)
    assert np.array_equal(cut[within], full[within])  # exact up to the horizon
    beyond = (full > horizon) | (full == UNSEEN)
    assert (cut[beyond] == horizon + 1).all()  # beyond it: the horizon, a lower bound
    assert np.array_equal(cut[full < UNSEEN], full[full < UNSEEN])  # no state: none still


def _moves_cell_by_cell(cell: float, swings: np.ndarray, overlap: np.ndarray, cost: np.ndarray,
                        yaws: np.ndarray) -> dict:
    """Per (yaw bin, turn): {(cell offset, shares a cell): cost units}, the rule spelt out."""
    table: dict = {}
    for b, yaw in enumerate(yaws):
        c, s = math.cos(yaw), math.sin(yaw)
        for j in range(swings.shape[0]):
            fx = math.floor((c * swings[j, 0] - s * swings[j, 1]) / cell)
            fy = math.floor((s * swings[j, 0] + c * swings[j, 1]) / cell)
            for ddx, ddy in ((0, 0), (1, 0), (0, 1), (1, 1)):
                best = table.setdefault((b, int(swings[j, 2])), {}).setdefault(
                    (fx + ddx, fy + ddy), [math.inf, math.inf])
                slot = 1 if overlap[j] else 0
                best[slot] = min(best[slot], int(cost[j]))
    out = {}
    for key, cells in table.items():
        out[key] = ({(d, False): apart for d, (apart, _) in cells.items() if apart < math.inf}
                    | {(d, True): shared for d, (apart, shared) in cells.items()
                       if shared < apart})
    return out


def test_the_per_foot_moves_keep_the_cheapest_swing_onto_each_cell():
    sc = load("obstacle-avoidance")
    setup = load_planning("config/planner.toml", ["feasibility.flatness_tolerance=0.0"])
    planner = Planner(sc.rasterise(), setup.config, setup.capability)
    bound = LatticeBound.__new__(LatticeBound)  # only the move table: no map tables built
    bound.cell = LatticeBound.CELL
    yaws = 0.3 + np.arange(LatticeBound.YAW_BINS) * 2.0 * math.pi / LatticeBound.YAW_BINS
    for left in (False, True):
        swings = LatticeBound.swings(planner.checker, left)
        turns, moves, move_overlap, move_cost, count = bound._moves(*swings, yaws)
        expected = _moves_cell_by_cell(bound.cell, *swings, yaws)
        for b in range(len(yaws)):
            for t, turn in enumerate(turns):
                got = {((int(moves[b, t, m, 0]), int(moves[b, t, m, 1])),
                        bool(move_overlap[b, t, m])): int(move_cost[b, t, m])
                       for m in range(count[b, t])}
                assert len(got) == count[b, t]  # no move listed twice
                assert got == expected[(b, int(turn))]
