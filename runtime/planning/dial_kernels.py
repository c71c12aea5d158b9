"""Dial's algorithm, compiled: least integer costs to a goal over a layered grid of cells.

Both bounds in A*'s heuristic that count costs over footholds
(``lattice_kernels.lattice_cost_to_go``: the chain of footholds;
``astar_kernels.foot_cost_to_go``: one foot's own swings) are least-cost
searches backwards from the goal over states (layer, iy, ix): a layer is a
yaw bin (and a side), a cell a map block. They differ only in their moves,
which they hand over as a table: :func:`costs_to_go` is the search itself.

A horizon (``probe``, ``ratio``, ``margin``) stops the search early: once one
of the ``probe`` states (the start's) is settled at cost c, the search settles
every state up to max(ratio c, c + margin) and gives each state not settled by
then that horizon plus one. Dial's order makes this a lower bound still (a state
settles at its least cost, so one unsettled costs more than the horizon, or
cannot reach the goal at all): a replan's tables cover the region around the
start and goal that its search looks at, not the whole map.

Edges cost whole units from 1 to ``span - 1``, so every cost still queued lies
within ``span`` of the one being expanded: ``span`` buckets, one per cost
modulo ``span``, hold the queue (Dial's bucket queue). An entry (state, cost)
sits in a pool linked per bucket; a state queued again (it improved) leaves a
stale entry behind, skipped when its cost no longer matches.
"""

from __future__ import annotations

import math

import numpy as np

from runtime.jit import njit

UNSEEN = -1  # dist: a state no move has reached (yet); below it: no state there at all

_EPS = 1e-9  # [m] slack for float round-off in height comparisons


@njit
def costs_to_go(dist: np.ndarray, seeds: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                layer_yaw: np.ndarray, first: np.ndarray, move_layer: np.ndarray,
                move_shift: np.ndarray, move_cost: np.ndarray, move_rise: np.ndarray,
                probe: np.ndarray, ratio: float, margin: int) -> None:
    """Least cost to the goal of every state, in ``dist`` (in place), by Dial's algorithm.

    A move leads from a state A to a state B (the search runs backwards, from B
    to A); the moves into a state of layer b are ``first[b] .. first[b + 1]``:
    A is in layer ``move_layer[i]``, at cell (ix_b, iy_b) - ``move_shift[i]``,
    and the move costs ``move_cost[i]`` units. A and B must allow footstep
    heights within ``move_rise[i]`` [m] of each other: their intervals
    [lo, hi] (of A's and B's yaw bin ``layer_yaw``) must come that close.

    Args:
        dist: int32 [layers, ny, nx]: on entry the seeds' costs (>= 0),
            :data:`UNSEEN` where a state may be, anything lower where none is
            (left as it is); on return, every state's least cost, or
            :data:`UNSEEN` where no move chain reaches a seed.
        seeds: int64 [k] states (layer * ny + iy) * nx + ix whose costs ``dist`` holds.
        lo: [yaw bins, ny, nx] lowest footstep height [m] there.
        hi: [yaw bins, ny, nx] highest footstep height [m] there.
        layer_yaw: int64 [layers] the yaw bin of each layer (indexes ``lo``, ``hi``).
        first: int64 [layers + 1] where each layer's moves start in the tables below.
        move_layer: int64 [moves] the layer A lies in.
        move_shift: int64 [moves, 2] (dix, diy) from A's cell to B's.
        move_cost: int64 [moves] cost units, >= 1.
        move_rise: float64 [moves] largest height difference [m] across the move.
        probe: int64 [p] states (as ``seeds``) whose settling sets the horizon; empty
            (or ``ratio`` <= 0): no horizon, every state's least cost.
        ratio: The horizon is ``ratio`` times the first probe state's cost ...
        margin: ... and at least that cost plus ``margin`` units.
    """
    layers, ny, nx = dist.shape
    # The search runs on flat copies with a border as wide as the longest move, where no
    # state is: a move is then one added offset and needs no bounds test (the ~100 M
    # relaxations of a 3 m map are the whole cost), and a cell's (lo, hi) share a line.
    pad = 0
    span = 1
    for i in range(move_cost.shape[0]):
        pad = max(pad, abs(move_shift[i, 0]), abs(move_shift[i, 1]))
        span = max(span, move_cost[i] + 1)
    most = 1  # moves into one state, at most
    for b in range(layers):
        most = max(most, first[b + 1] - first[b])
    width = nx + 2 * pad
    plane = (ny + 2 * pad) * width
    flat = np.full(layers * plane, UNSEEN - 1, dtype=np.int32)
    for layer in range(layers):
        for iy in range(ny):
            row = layer * plane + (iy + pad) * width + pad
            for ix in range(nx):
                flat[row + ix] = dist[layer, iy, ix]
    bins = lo.shape[0]
    band = np.zeros(2 * bins * plane)  # [2 k]: lo, [2 k + 1]: hi of flat cell k
    for yb in range(bins):
        for iy in range(ny):
            row = yb * plane + (iy + pad) * width + pad
            for ix in range(nx):
                band[2 * (row + ix)] = lo[yb, iy, ix]
                band[2 * (row + ix) + 1] = hi[yb, iy, ix]
    # a move into the same state as another, dearer and allowing no more rise, changes no
    # cost: left out (the lattice's moves are half such duplicates: neighbouring primitives'
    # landing squares share cells)
    n_moves = move_cost.shape[0]
    state_offset = np.empty(n_moves, dtype=np.int64)  # A's flat index minus B's cell
    band_offset = np.empty(n_moves, dtype=np.int64)  # A's (lo, hi) index minus B's cell
    step_cost = np.empty(n_moves, dtype=np.int32)
    rise_of = np.empty(n_moves)
    kept_first = np.zeros(layers + 1, dtype=np.int64)
    kept = 0
    for b in range(layers):
        for i in range(first[b], first[b + 1]):
            dominated = False
            for j in range(first[b], first[b + 1]):
                if (j == i or move_layer[j] != move_layer[i]
                        or move_shift[j, 0] != move_shift[i, 0]
                        or move_shift[j, 1] != move_shift[i, 1]
                        or move_cost[j] > move_cost[i] or move_rise[j] < move_rise[i]):
                    continue
                if (move_cost[j] < move_cost[i] or move_rise[j] > move_rise[i]) or j < i:
                    dominated = True
                    break
            if dominated:
                continue
            shift = move_shift[i, 1] * width + move_shift[i, 0]
            state_offset[kept] = move_layer[i] * plane - shift
            band_offset[kept] = layer_yaw[move_layer[i]] * plane - shift
            step_cost[kept] = move_cost[i]
            rise_of[kept] = move_rise[i] + _EPS
            kept += 1
        kept_first[b + 1] = kept
    # the pool: an entry per state queued (a state improved again adds one); grown on demand
    capacity = layers * ny * nx + 16
    entry_state = np.empty(capacity, dtype=np.int64)
    entry_cost = np.empty(capacity, dtype=np.int64)
    entry_next = np.empty(capacity, dtype=np.int64)
    head = np.full(span, -1, dtype=np.int64)
    used = 0
    live = 0
    for seed in seeds:
        layer = seed // (ny * nx)
        state = layer * plane + ((seed // nx) % ny + pad) * width + seed % nx + pad
        cost = flat[state]
        entry_state[used] = state
        entry_cost[used] = cost
        entry_next[used] = head[cost % span]
        head[cost % span] = used
        used += 1
        live += 1
    probes = np.empty(probe.shape[0], dtype=np.int64)
    for q in range(probe.shape[0]):
        layer = probe[q] // (ny * nx)
        probes[q] = layer * plane + ((probe[q] // nx) % ny + pad) * width + probe[q] % nx + pad
    horizon = -1  # [units] none yet
    current = 0
    while live > 0:
        if 0 <= horizon < current:
            break
        bucket = current % span
        e = head[bucket]
        head[bucket] = -1
        while e >= 0:
            nxt = entry_next[e]
            live -= 1
            k = entry_cost[e]
            if k != current:  # belongs to a later round of this bucket
                entry_next[e] = head[bucket]
                head[bucket] = e
                live += 1
                e = nxt
                continue
            state = entry_state[e]
            e = nxt
            if flat[state] != k:
                continue  # stale: reached more cheaply since
            if used + most > entry_state.shape[0]:  # grow the pool
                bigger = 2 * entry_state.shape[0]
                es = np.empty(bigger, dtype=np.int64)
                ec = np.empty(bigger, dtype=np.int64)
                en = np.empty(bigger, dtype=np.int64)
                es[:used] = entry_state[:used]
                ec[:used] = entry_cost[:used]
                en[:used] = entry_next[:used]
                entry_state, entry_cost, entry_next = es, ec, en
            layer_b = state // plane
            cell = state - layer_b * plane
            at_b = 2 * (layer_yaw[layer_b] * plane + cell)
            lo_b = band[at_b]
            hi_b = band[at_b + 1]
            for i in range(kept_first[layer_b], kept_first[layer_b + 1]):
                a = cell + state_offset[i]
                old = flat[a]
                cost = k + step_cost[i]
                if old < UNSEEN or 0 <= old <= cost:
                    continue  # no state there (the border too), or reached as cheaply
                at_a = 2 * (cell + band_offset[i])
                rise = rise_of[i]
                if lo_b - band[at_a + 1] > rise or band[at_a] - hi_b > rise:
                    continue
                flat[a] = cost
                entry_state[used] = a
                entry_cost[used] = cost
                entry_next[used] = head[cost % span]
                head[cost % span] = used
                used += 1
                live += 1
        if horizon < 0 and ratio > 0.0:
            for q in range(probes.shape[0]):
                if 0 <= flat[probes[q]] <= current:  # settled: every cheaper state is too
                    horizon = max(int(math.ceil(ratio * current)), current + margin)
                    break
        current += 1
    if live > 0:  # stopped at the horizon: whatever is not settled costs more
        for k in range(flat.shape[0]):
            if flat[k] == UNSEEN or flat[k] > horizon:
                flat[k] = horizon + 1
    for layer in range(layers):
        for iy in range(ny):
            row = layer * plane + (iy + pad) * width + pad
            for ix in range(nx):
                dist[layer, iy, ix] = flat[row + ix]


@njit
def layer_states(cells: np.ndarray, layers: int, plane: int) -> np.ndarray:
    """The states layer * plane + cell of every cell in ``cells``, over every layer."""
    out = np.empty(cells.shape[0] * layers, dtype=np.int64)
    for layer in range(layers):
        for q in range(cells.shape[0]):
            out[layer * cells.shape[0] + q] = layer * plane + cells[q]
    return out


__all__ = ["UNSEEN", "costs_to_go", "layer_states"]
