"""Compiled A* over double-support stances: binary heap, state hash table, expansion loop.

The search state lives in arrays owned by the caller (``runtime.planning.astar``),
so a call can stop when an array is full (``SEARCH_FULL``), the caller grows
it, and the next call resumes exactly where this one stopped. Everything is
deterministic: ties in the heap go to the larger cost-to-come (deeper first),
then to the lower vertex index.

Arrays, grouped as tuples so the kernels' signatures stay readable:

- ``terrain`` = (elevation [ny, nx], blocks [3, nby, nbx], blend [2, n], c_start,
  c_end, c_top, body blocks [3, ., .]): the map and the swing basis
  (``feasibility.StepChecker``);
- ``feas``: float64 [FEAS_SIZE] of the R1-R3 scalars (``feasibility_kernels.F_*``);
- ``tree`` = (support, swing, support_left, parent, depth, apex, cost, mid_x,
  mid_y, mid_z, heading, active, bucket_head, bucket_next, geometry, ny, nx) of
  a ``model.Tree`` (``Tree.arrays()``);
- ``heap`` = (f, g, vertex) and ``table`` = (keys [T, 7], vertex [T], g [T],
  closed [T]);
- ``counters``: int64 [5] = vertex count, heap size, table entries used,
  expansions done, inconsistent states waiting for the next pass (ARA*);
- ``bounds`` = (goal (x, y, radius), hops [nby, nbx], hops_geometry (ox, oy,
  block size), level [2, bins, ny, nx], feet [2, bins, ny, nx], lattice [8],
  scalars (reach [m], unit)): the heuristic's tables (``cost_to_go.CostToGo.bounds``);
- ``primitives`` = (offsets for a right support, offsets for a left support) [n, 3].
"""

from __future__ import annotations

import math

import numpy as np

from runtime.angles import wrap_angle
from runtime.jit import njit
from runtime.planning.foot_bound_kernels import foot_cost
from runtime.planning.lattice_kernels import lattice_cost
from runtime.planning.step_cost import step_cost
from runtime.planning.tree_kernels import FEASIBLE, add_vertex, check_step

# counters layout
C_COUNT, C_HEAP, C_USED, C_EXPANSIONS, C_INCONSISTENT = range(5)

SEARCH_FOUND = 0  # a stance in the goal region was expanded: the best under the bound
SEARCH_EXHAUSTED = 1  # no open stance left: nothing under the bound reaches the goal
SEARCH_LIMIT = 2  # the expansion limit was reached
SEARCH_FULL = 3  # an array is full: grow it and call again

_EPS = 1e-9


# -- heap ------------------------------------------------------------------------------------

@njit
def _before(f: np.ndarray, g: np.ndarray, v: np.ndarray, i: int, j: int) -> bool:
    if f[i] != f[j]:
        return f[i] < f[j]
    if g[i] != g[j]:
        return g[i] > g[j]
    return v[i] < v[j]


@njit
def _swap(f: np.ndarray, g: np.ndarray, v: np.ndarray, i: int, j: int) -> None:
    f[i], f[j] = f[j], f[i]
    g[i], g[j] = g[j], g[i]
    v[i], v[j] = v[j], v[i]


@njit
def heap_push(heap: tuple, counters: np.ndarray, f_value: float, g_value: float,
              vertex: int) -> None:
    """Insert (f, g, vertex); the caller made sure there is room."""
    f, g, v = heap
    i = counters[C_HEAP]
    counters[C_HEAP] += 1
    f[i] = f_value
    g[i] = g_value
    v[i] = vertex
    while i > 0:
        up = (i - 1) // 2
        if not _before(f, g, v, i, up):
            break
        _swap(f, g, v, i, up)
        i = up


@njit
def heap_pop(heap: tuple, counters: np.ndarray) -> tuple[float, float, int]:
    """Remove and return the first (f, g, vertex)."""
    f, g, v = heap
    top = (f[0], g[0], v[0])
    n = counters[C_HEAP] - 1
    counters[C_HEAP] = n
    if n > 0:
        f[0] = f[n]
        g[0] = g[n]
        v[0] = v[n]
        i = 0
        while True:
            a = 2 * i + 1
            if a >= n:
                break
            b = a + 1
            c = b if b < n and _before(f, g, v, b, a) else a
            if not _before(f, g, v, c, i):
                break
            _swap(f, g, v, c, i)
            i = c
    return top


# -- state table -----------------------------------------------------------------------------

@njit
def state_key(out: np.ndarray, support: np.ndarray, swing: np.ndarray, support_left: bool,
              position_quantum: float, yaw_quantum: float) -> None:
    """The quantised stance: stances whose feet agree this closely are one state."""
    out[0] = 1 if support_left else 0
    out[1] = int(math.floor(support[0] / position_quantum + 0.5))
    out[2] = int(math.floor(support[1] / position_quantum + 0.5))
    out[3] = int(math.floor(wrap_angle(support[3]) / yaw_quantum + 0.5))
    out[4] = int(math.floor(swing[0] / position_quantum + 0.5))
    out[5] = int(math.floor(swing[1] / position_quantum + 0.5))
    out[6] = int(math.floor(wrap_angle(swing[3]) / yaw_quantum + 0.5))


@njit
def table_slot(keys: np.ndarray, vertex: np.ndarray, key: np.ndarray) -> int:
    """Slot holding ``key``, or the empty slot where it belongs (open addressing)."""
    mask = keys.shape[0] - 1
    h = 1469598103934665603
    for k in range(7):
        h = (h ^ key[k]) * 1099511628211
        h ^= h >> 29  # mix the high bits down: the mask keeps the low ones
    i = h & mask
    while vertex[i] >= 0:
        same = True
        for k in range(7):
            if keys[i, k] != key[k]:
                same = False
                break
        if same:
            return i
        i = (i + 1) & mask
    return i


@njit
def table_rehash(old: tuple, new: tuple) -> None:
    """Move every entry of the ``old`` table into the (larger, empty) ``new`` one."""
    okeys, overtex, og, oclosed = old
    nkeys, nvertex, ng, nclosed = new
    for i in range(okeys.shape[0]):
        if overtex[i] < 0:
            continue
        j = table_slot(nkeys, nvertex, okeys[i])
        nkeys[j] = okeys[i]
        nvertex[j] = overtex[i]
        ng[j] = og[i]
        nclosed[j] = oclosed[i]


# -- the search ------------------------------------------------------------------------------

@njit
def cost_to_go(x: float, y: float, yaw: float, placed_left: bool, other: np.ndarray,
               dist: float, bounds: tuple) -> float:
    """Admissible cost left once a foot is placed at (x, y, yaw); -1 when none can reach.

    ``other``: the pose of the other foot (the one that moves next); ``dist``: the
    feet midpoint's distance [m] to the goal centre. The largest of (``bounds``,
    module docstring): the planar bound (one step moves the midpoint at most one
    reach) and the
    foothold hops from the map block of (x, y) (``hops_geometry`` = (ox, oy,
    block size); -1 = unreachable, -2 = no foothold, no bound), both in steps
    times ``unit`` (the cheapest step); the oriented lattice's cost
    (``lattice_kernels.lattice_cost``, which counts turning too); and the sum of
    both feet's own swings (:func:`foot_cost`: a foot changes level only by a
    swing longer than its sole).
    """
    goal, hops, hops_geometry, level, feet, lattice, scalars = bounds
    reach = scalars[0]
    unit = scalars[1]  # the cheapest step's cost
    gap = dist - goal[2]
    steps = 0 if gap <= 0.0 else int(math.ceil(gap / reach - 1e-9))
    bx = int(math.floor((x - hops_geometry[0]) / hops_geometry[2]))
    by = int(math.floor((y - hops_geometry[1]) / hops_geometry[2]))
    if 0 <= by < hops.shape[0] and 0 <= bx < hops.shape[1]:
        value = hops[by, bx]
        if value == -1:
            return -1.0
        steps = max(steps, value)
    chain = lattice_cost(level, lattice, x, y, yaw, placed_left)
    if chain < 0.0:
        return -1.0
    placed = foot_cost(feet, lattice, x, y, yaw, placed_left)
    moving = foot_cost(feet, lattice, other[0], other[1], other[3], not placed_left)
    if placed < 0.0 or moving < 0.0:
        return -1.0
    return max(unit * steps, chain, placed + moving)


@njit
def open_roots(tree: tuple, heap: tuple, table: tuple, counters: np.ndarray, bounds: tuple,
               weight: float, bound: float, quantum: np.ndarray) -> None:
    """Open every vertex already in the tree (the start, or a carried-over subtree)."""
    support, swing, support_left = tree[0], tree[1], tree[2]
    cost, mid_x, mid_y = tree[6], tree[7], tree[8]
    keys, slot_vertex, slot_g = table[0], table[1], table[2]
    goal = bounds[0]
    key = np.empty(7, dtype=np.int64)
    for i in range(counters[C_COUNT]):
        dist = math.sqrt((mid_x[i] - goal[0]) ** 2 + (mid_y[i] - goal[1]) ** 2)
        h = 0.0 if dist <= goal[2] else cost_to_go(
            support[i, 0], support[i, 1], support[i, 3], support_left[i], swing[i], dist, bounds)
        if h < 0.0 or cost[i] + h >= bound - _EPS:
            continue
        state_key(key, support[i], swing[i], support_left[i], quantum[0], quantum[1])
        slot = table_slot(keys, slot_vertex, key)
        if slot_vertex[slot] >= 0 and slot_g[slot] <= cost[i]:
            continue
        if slot_vertex[slot] < 0:
            counters[C_USED] += 1
        keys[slot] = key
        slot_vertex[slot] = i
        slot_g[slot] = cost[i]
        heap_push(heap, counters, cost[i] + weight * h, cost[i], i)


@njit
def reopen(tree: tuple, heap: tuple, table: tuple, counters: np.ndarray, bounds: tuple,
           weight: float, bound: float, keep_closed: bool) -> None:
    """Start a new pass over an earlier pass's states, with a new ``weight`` (and heuristic).

    The heap is rebuilt with the new keys, and only states that could still beat
    ``bound`` are queued. ``keep_closed`` (ARA*): the states the earlier passes
    expanded stay closed, and the pass goes on from the open ones and the
    inconsistent ones (closed, then reached more cheaply: :func:`expand` with
    ``track_inconsistent``), so a new pass expands only what changed. Otherwise
    (restarting weighted A*) every state seen becomes open again with its cost
    so far; children the earlier pass reached as cheaply are then skipped before
    any terrain check, but re-expanding known ground still counts.
    """
    support, swing, support_left = tree[0], tree[1], tree[2]
    mid_x, mid_y = tree[7], tree[8]
    slot_vertex, slot_g, slot_closed = table[1], table[2], table[3]
    goal = bounds[0]
    counters[C_HEAP] = 0
    counters[C_INCONSISTENT] = 0  # queued here with the open ones
    for slot in range(slot_vertex.shape[0]):
        v = slot_vertex[slot]
        if v < 0 or (keep_closed and slot_closed[slot]):
            continue
        slot_closed[slot] = False
        g = slot_g[slot]
        dist = math.sqrt((mid_x[v] - goal[0]) ** 2 + (mid_y[v] - goal[1]) ** 2)
        h = 0.0 if dist <= goal[2] else cost_to_go(
            support[v, 0], support[v, 1], support[v, 3], support_left[v], swing[v], dist, bounds)
        if h < 0.0 or g + h >= bound - _EPS:
            continue
        heap_push(heap, counters, g + weight * h, g, v)


@njit
def expand(terrain: tuple, feas: np.ndarray, primitives: tuple, bounds: tuple, weight: float,
           bound: float, quantum: np.ndarray, max_expansions: int, weights: np.ndarray,
           rules: np.ndarray, tree: tuple, heap: tuple, table: tuple, counters: np.ndarray,
           rejections: np.ndarray, track_inconsistent: bool) -> tuple[int, int]:
    """Run (weighted) A* until a goal stance is expanded, the heap empties, or a limit.

    f = g + weight * h with g the cost so far (``step_cost.step_cost`` with
    ``weights``) and h the admissible cost to go (:func:`cost_to_go`); children
    with g + h >= bound are pruned (only plans cheaper than ``bound`` are looked
    for). The goal test is on expansion, so
    with weight 1 the plan found is the cheapest (up to the state quantum).

    A state is expanded at most once per pass. ``track_inconsistent`` (ARA*):
    a closed state reached more cheaply (weight > 1 closes states before their
    cheapest cost is known) takes the cheaper path and is left for the next
    pass (:func:`reopen` with ``keep_closed``); otherwise it is ignored.

    Returns:
        (status SEARCH_*, goal vertex or -1).
    """
    support, swing, support_left = tree[0], tree[1], tree[2]
    mid_x, mid_y = tree[7], tree[8]
    keys, slot_vertex, slot_g, slot_closed = table
    offsets_right_support, offsets_left_support = primitives
    goal = bounds[0]
    capacity = support.shape[0]
    heap_capacity = heap[0].shape[0]
    table_size = keys.shape[0]
    n_prims = offsets_right_support.shape[0]
    key = np.empty(7, dtype=np.int64)
    pose = np.empty(4)
    while counters[C_HEAP] > 0:
        if counters[C_EXPANSIONS] >= max_expansions:
            return SEARCH_LIMIT, -1
        if (counters[C_COUNT] + n_prims > capacity or counters[C_HEAP] + n_prims > heap_capacity
                or 2 * (counters[C_USED] + n_prims) > table_size):
            return SEARCH_FULL, -1
        _, g, near = heap_pop(heap, counters)
        state_key(key, support[near], swing[near], support_left[near], quantum[0], quantum[1])
        slot = table_slot(keys, slot_vertex, key)
        if slot_closed[slot] or g > slot_g[slot] + _EPS:
            continue  # a stale heap entry: the state was reached more cheaply
        slot_closed[slot] = True
        if (mid_x[near] - goal[0]) ** 2 + (mid_y[near] - goal[1]) ** 2 <= goal[2] * goal[2]:
            return SEARCH_FOUND, near
        counters[C_EXPANSIONS] += 1
        sup_left = support_left[near]
        offsets = offsets_left_support if sup_left else offsets_right_support
        sx = support[near, 0]
        sy = support[near, 1]
        syaw = support[near, 3]
        c = math.cos(syaw)
        s = math.sin(syaw)
        for j in range(n_prims):
            x = sx + c * offsets[j, 0] - s * offsets[j, 1]
            y = sy + s * offsets[j, 0] + c * offsets[j, 1]
            yaw = syaw + offsets[j, 2]
            # the cheap tests first: the state (it needs no height), then a lower bound on
            # the cost (no height change) against the best known and the bound; only a
            # step that could still help pays for R1-R3
            pose[0] = x
            pose[1] = y
            pose[3] = yaw
            state_key(key, pose, support[near], not sup_left, quantum[0], quantum[1])
            child_slot = table_slot(keys, slot_vertex, key)
            known = slot_vertex[child_slot] >= 0
            closed = known and slot_closed[child_slot]
            if closed and not track_inconsistent:
                continue
            g_low = g + step_cost(support[near], swing[near], sup_left, x, y, swing[near, 2],
                                  yaw, weights)
            if known and slot_g[child_slot] <= g_low + _EPS:
                continue
            mx = 0.5 * (x + sx)
            my = 0.5 * (y + sy)
            dist = math.sqrt((mx - goal[0]) ** 2 + (my - goal[1]) ** 2)
            h = 0.0 if dist <= goal[2] else cost_to_go(x, y, yaw, not sup_left, support[near],
                                                       dist, bounds)
            if h < 0.0 or g_low + h >= bound - _EPS:
                rejections[rejections.shape[0] - 1] += 1
                continue
            slot, z, apex = check_step(terrain, feas, rules, support[near], swing[near],
                                       sup_left, x, y, yaw)
            if slot != FEASIBLE:
                rejections[slot] += 1
                continue
            g_child = g + step_cost(support[near], swing[near], sup_left, x, y, z, yaw, weights)
            if g_child + h >= bound - _EPS:
                rejections[rejections.shape[0] - 1] += 1
                continue
            if known and slot_g[child_slot] <= g_child + _EPS:
                continue
            if not known:
                counters[C_USED] += 1
            child = counters[C_COUNT]
            add_vertex(tree, child, x, y, z, yaw, near, apex, g_child)
            counters[C_COUNT] = child + 1
            keys[child_slot] = key
            slot_vertex[child_slot] = child
            slot_g[child_slot] = g_child
            if closed:  # inconsistent: open again, but queued by the next pass only
                slot_closed[child_slot] = False
                counters[C_INCONSISTENT] += 1
                continue
            heap_push(heap, counters, g_child + weight * h, g_child, child)
    return SEARCH_EXHAUSTED, -1
