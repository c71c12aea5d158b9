"""A* over the same catalogue and checks: the cheapest-plan reference, and the anytime passes.

States are double-support stances; two stances whose feet agree within
``position_quantum`` / ``yaw_quantum`` are the same state. Steps cost
``step_cost.step_cost``; the heuristic is ``cost_to_go.CostToGo`` (admissible:
the largest of the planar, foothold, lattice and per-foot bounds), so with
weight 1 the first goal stance expanded is the cheapest plan (up to the state
quantum). The search itself is compiled (``astar_kernels``); :func:`search`
grows its arrays between calls and checks the wall-clock safety cap.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from runtime.planning import astar_kernels as ak
from runtime.planning.config import AstarParams
from runtime.planning.cost_to_go import CostToGo
from runtime.planning.feasibility import StepChecker
from runtime.planning.feasibility_kernels import REJECTION_SLOTS
from runtime.planning.model import Goal, Tree
from runtime.planning.rrt import GrowthOutcome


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
    primitives = (checker.offsets(False), checker.offsets(True))
    n_children = len(checker.catalogue)
    if state is None or state.counters[ak.C_USED] == 0:
        state = state if state is not None else SearchState(tree.count)
        state.counters[ak.C_COUNT] = tree.count
        state.make_room(tree, tree.count)
        ak.open_roots(tree.arrays(), state.heap, state.table, state.counters, heuristic.bounds,
                      weight, cap, quantum)
    else:
        state.ensure_heap(int(state.counters[ak.C_USED]))
        ak.reopen(tree.arrays(), state.heap, state.table, state.counters, heuristic.bounds,
                  weight, cap, keep_closed)
    first = int(state.counters[ak.C_EXPANSIONS])  # this pass counts from here
    limit += first
    timed = deadline is not None and clock is not None
    while True:
        done = int(state.counters[ak.C_EXPANSIONS])
        stop = min(limit, done + SEARCH_CHUNK) if timed else limit
        status, vertex = ak.expand(
            checker.terrain, checker.feas, primitives, heuristic.bounds, float(weight), cap,
            quantum, int(stop), checker.weights, checker.rules, tree.arrays(), state.heap,
            state.table, state.counters, rejections, keep_closed)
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
