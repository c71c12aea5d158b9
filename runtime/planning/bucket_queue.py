"""Dial's bucket queue, compiled: states popped in increasing integer cost.

Both backward searches that build A*'s bounds (``lattice_kernels.lattice_cost_to_go``,
``astar_kernels.foot_cost_to_go``) run Dial's algorithm over integer costs
whose edges cost between 1 and ``span - 1`` units: every cost still queued
lies within ``span`` of the one being popped, so ``span`` buckets, one per
cost modulo ``span``, hold the queue. An entry is (state, cost) in a pool
linked per bucket; the pool grows when a state is queued again (it improved),
and the caller skips stale entries (its cost table holds a lower cost).

The queue is a tuple ``(entry_state, entry_cost, entry_next, head)`` and its
counters an int64 array (``Q_*``), so that callers stay plain loops::

    queue, counters = queue_new(capacity, span)
    queue = queue_push(queue, counters, state, 0)
    while True:
        state, cost = queue_pop(queue, counters)
        if state < 0:
            break
        ...  # queue = queue_push(queue, counters, successor, cost + edge)
"""

from __future__ import annotations

import numpy as np

from runtime.jit import njit

Q_USED, Q_LIVE, Q_CURRENT, Q_CURSOR = range(4)  # counters layout
Q_SIZE = 4


@njit
def queue_new(capacity: int, span: int) -> tuple[tuple, np.ndarray]:
    """An empty queue with room for ``capacity`` entries and edges below ``span`` units."""
    queue = (np.empty(capacity, dtype=np.int64), np.empty(capacity, dtype=np.int32),
             np.empty(capacity, dtype=np.int64), np.full(span, -1, dtype=np.int64))
    counters = np.zeros(Q_SIZE, dtype=np.int64)
    counters[Q_CURRENT] = -1  # the first pop starts the round of cost 0
    counters[Q_CURSOR] = -1
    return queue, counters


@njit
def queue_push(queue: tuple, counters: np.ndarray, state: int, cost: int) -> tuple:
    """Queue ``state`` at ``cost`` (no lower than the last popped); returns the (grown) queue."""
    entry_state, entry_cost, entry_next, head = queue
    used = counters[Q_USED]
    if used == entry_state.shape[0]:  # grow the entry pool
        bigger = 2 * used
        es = np.empty(bigger, dtype=np.int64)
        ec = np.empty(bigger, dtype=np.int32)
        en = np.empty(bigger, dtype=np.int64)
        es[:used] = entry_state[:used]
        ec[:used] = entry_cost[:used]
        en[:used] = entry_next[:used]
        entry_state, entry_cost, entry_next = es, ec, en
    bucket = cost % head.shape[0]
    entry_state[used] = state
    entry_cost[used] = cost
    entry_next[used] = head[bucket]
    head[bucket] = used
    counters[Q_USED] = used + 1
    counters[Q_LIVE] += 1
    return entry_state, entry_cost, entry_next, head


@njit
def queue_pop(queue: tuple, counters: np.ndarray) -> tuple[int, int]:
    """The next (state, cost) in increasing cost (stale entries included); (-1, -1) when empty.

    A round detaches the bucket of the current cost and walks it: entries of a
    later cost in the same bucket go back into it, the others are returned one
    by one. Pushes made between pops land in other buckets (their cost is
    higher, and below the current one plus ``span``).
    """
    entry_state, entry_cost, entry_next, head = queue
    span = head.shape[0]
    while counters[Q_LIVE] > 0:
        e = counters[Q_CURSOR]
        if e < 0:  # this round is done: start the next cost's
            counters[Q_CURRENT] += 1
            bucket = counters[Q_CURRENT] % span
            counters[Q_CURSOR] = head[bucket]
            head[bucket] = -1
            continue
        counters[Q_CURSOR] = entry_next[e]
        counters[Q_LIVE] -= 1
        if entry_cost[e] != counters[Q_CURRENT]:  # belongs to a later round of this bucket
            bucket = counters[Q_CURRENT] % span
            entry_next[e] = head[bucket]
            head[bucket] = e
            counters[Q_LIVE] += 1
            continue
        return entry_state[e], entry_cost[e]
    return -1, -1


__all__ = ["Q_CURRENT", "Q_CURSOR", "Q_LIVE", "Q_SIZE", "Q_USED", "queue_new", "queue_pop",
           "queue_push"]
