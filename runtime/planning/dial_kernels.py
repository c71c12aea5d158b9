"""Dial's algorithm, compiled: least integer costs to a goal over a layered grid of cells.

Both bounds in A*'s heuristic that count costs over footholds
(``lattice_kernels.lattice_cost_to_go``: the chain of footholds;
``astar_kernels.foot_cost_to_go``: one foot's own swings) are least-cost
searches backwards from the goal over states (layer, iy, ix): a layer is a
yaw bin (and a side), a cell a map block. They differ only in their moves,
which they hand over as a table: :func:`costs_to_go` is the search itself.

Edges cost whole units from 1 to ``span - 1``, so every cost still queued lies
within ``span`` of the one being expanded: ``span`` buckets, one per cost
modulo ``span``, hold the queue (Dial's bucket queue). An entry (state, cost)
sits in a pool linked per bucket; a state queued again (it improved) leaves a
stale entry behind, skipped when its cost no longer matches.
"""

from __future__ import annotations

import numpy as np

from runtime.jit import njit

UNSEEN = -1  # dist: a state no move has reached (yet); below it: no state there at all

_EPS = 1e-9  # [m] slack for float round-off in height comparisons


@njit
def costs_to_go(dist: np.ndarray, seeds: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                layer_yaw: np.ndarray, first: np.ndarray, move_layer: np.ndarray,
                move_shift: np.ndarray, move_cost: np.ndarray, move_rise: np.ndarray) -> None:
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
    """
    layers, ny, nx = dist.shape
    plane = ny * nx
    span = 1
    most = 1  # moves into one state, at most
    for b in range(layers):
        most = max(most, first[b + 1] - first[b])
    for i in range(move_cost.shape[0]):
        span = max(span, move_cost[i] + 1)
    # the pool: room for every state once; it grows when a state improves more than once
    capacity = layers * plane + 16
    entry_state = np.empty(capacity, dtype=np.int64)
    entry_cost = np.empty(capacity, dtype=np.int64)
    entry_next = np.empty(capacity, dtype=np.int64)
    head = np.full(span, -1, dtype=np.int64)
    used = 0
    live = 0
    for state in seeds:
        cost = dist[state // plane, (state // nx) % ny, state % nx]
        entry_state[used] = state
        entry_cost[used] = cost
        entry_next[used] = head[cost % span]
        head[cost % span] = used
        used += 1
        live += 1
    current = 0
    while live > 0:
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
            ix_b = state % nx
            iy_b = (state // nx) % ny
            layer_b = state // plane
            if dist[layer_b, iy_b, ix_b] != k:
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
            yb = layer_yaw[layer_b]
            lo_b = lo[yb, iy_b, ix_b]
            hi_b = hi[yb, iy_b, ix_b]
            for i in range(first[layer_b], first[layer_b + 1]):
                ix = ix_b - move_shift[i, 0]
                iy = iy_b - move_shift[i, 1]
                if ix < 0 or iy < 0 or ix >= nx or iy >= ny:
                    continue
                layer_a = move_layer[i]
                old = dist[layer_a, iy, ix]
                cost = k + move_cost[i]
                if old < UNSEEN or 0 <= old <= cost:
                    continue  # no state there, or reached as cheaply
                ya = layer_yaw[layer_a]
                rise = move_rise[i] + _EPS
                if lo_b - hi[ya, iy, ix] > rise or lo[ya, iy, ix] - hi_b > rise:
                    continue
                dist[layer_a, iy, ix] = cost
                entry_state[used] = (layer_a * ny + iy) * nx + ix
                entry_cost[used] = cost
                entry_next[used] = head[cost % span]
                head[cost % span] = used
                used += 1
                live += 1
        current += 1


__all__ = ["UNSEEN", "costs_to_go"]
