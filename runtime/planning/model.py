"""Planner data: the goal, the search tree and the result.

Foot poses, stances and footsteps are the runtime's one vocabulary
(``runtime.footsteps``), re-exported here for the planner's callers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from runtime.footsteps import FootPose, Footstep, Stance


@dataclass(frozen=True)
class Goal:
    """Goal region G: a circle of ``radius`` [m] around (x, y) [m] (the feet midpoint)."""

    x: float
    y: float
    radius: float = 0.10

    def __post_init__(self) -> None:
        if not (math.isfinite(self.x) and math.isfinite(self.y)):
            raise ValueError("goal: position must be finite")
        if not (math.isfinite(self.radius) and self.radius > 0.0):
            raise ValueError(f"goal.radius: must be positive, got {self.radius}")

    def contains(self, x: float, y: float) -> bool:
        """Whether the planar point lies in the goal circle."""
        return (x - self.x) ** 2 + (y - self.y) ** 2 <= self.radius ** 2


class Tree:
    """Tree of double-support stances (vertex = (f_sup, f_swg)) in preallocated arrays.

    Vertex ``i`` holds the support pose ``support[i]`` (the foot placed last),
    the swing pose ``swing[i]``, whether the support is the left foot, its parent,
    depth (steps from the root), the apex of the step into it, the cost of the
    steps from the root, and the midpoint and heading the nearest-vertex metric
    reads.
    """

    support: np.ndarray  # [capacity, 4] f_sup (x, y, z, yaw)
    swing: np.ndarray  # [capacity, 4] f_swg
    support_left: np.ndarray  # [capacity] bool
    parent: np.ndarray  # [capacity] int, -1 for a root
    depth: np.ndarray  # [capacity] int, steps from the root
    apex: np.ndarray  # [capacity] swing apex [m] of the step into the vertex
    cost: np.ndarray  # [capacity] cost of the steps from the root (one per step, see cost)
    mid_x: np.ndarray  # [capacity] feet midpoint [m]
    mid_y: np.ndarray
    mid_z: np.ndarray
    heading: np.ndarray  # [capacity] mean foot yaw [rad]
    active: np.ndarray  # [capacity] bool, candidates for the nearest-vertex search
    bucket_next: np.ndarray  # [capacity] next vertex in the same bucket, -1 at the end

    def __init__(self, capacity: int = 1024,
                 bounds: tuple[float, float, float, float] = (-5.0, 5.0, -5.0, 5.0),
                 cell: float = 0.1) -> None:
        self.count = 0
        self.capacity = 0
        # bucket grid over the midpoints, for the nearest-vertex search (kernels)
        x_min, x_max, y_min, y_max = bounds
        self.index_geometry = np.array([x_min, y_min, cell], dtype=np.float64)
        self.index_shape = (max(1, math.ceil((y_max - y_min) / cell)),
                            max(1, math.ceil((x_max - x_min) / cell)))
        self.bucket_head = np.full(self.index_shape[0] * self.index_shape[1], -1, dtype=np.int64)
        self.reserve(max(16, capacity))

    def bucket_of(self, x: float, y: float) -> int:
        """Bucket of a midpoint (clamped to the grid)."""
        x0, y0, cell = self.index_geometry
        ny, nx = self.index_shape
        ix = min(max(math.floor((x - x0) / cell), 0), nx - 1)
        iy = min(max(math.floor((y - y0) / cell), 0), ny - 1)
        return int(iy * nx + ix)

    def reserve(self, capacity: int) -> None:
        """Make room for ``capacity`` vertices (keeps the existing ones)."""
        if capacity <= self.capacity:
            return
        old = self.count
        def grow(name: str, shape: tuple[int, ...], dtype: Any, fill: Any = 0) -> None:
            arr = np.full(shape, fill, dtype=dtype)
            if old:
                arr[:old] = getattr(self, name)[:old]
            setattr(self, name, arr)
        grow("support", (capacity, 4), np.float64)
        grow("swing", (capacity, 4), np.float64)
        grow("support_left", (capacity,), np.bool_)
        grow("parent", (capacity,), np.int64, -1)
        grow("depth", (capacity,), np.int64)
        grow("apex", (capacity,), np.float64, np.nan)
        grow("cost", (capacity,), np.float64)
        grow("mid_x", (capacity,), np.float64)
        grow("mid_y", (capacity,), np.float64)
        grow("mid_z", (capacity,), np.float64)
        grow("heading", (capacity,), np.float64)
        grow("active", (capacity,), np.bool_, True)
        grow("bucket_next", (capacity,), np.int64, -1)
        self.capacity = capacity

    def add(self, support: np.ndarray, swing: np.ndarray, support_left: bool, parent: int,
            apex: float, cost: float | None = None) -> int:
        """Append a vertex; return its index (``cost`` default: one more step than its parent)."""
        if self.count == self.capacity:
            self.reserve(2 * self.capacity)
        i = self.count
        self.support[i] = support
        self.swing[i] = swing
        self.support_left[i] = support_left
        self.parent[i] = parent
        self.depth[i] = 0 if parent < 0 else self.depth[parent] + 1
        self.apex[i] = apex
        self.cost[i] = (0.0 if parent < 0 else self.cost[parent] + 1.0) if cost is None else cost
        self.mid_x[i] = 0.5 * (support[0] + swing[0])
        self.mid_y[i] = 0.5 * (support[1] + swing[1])
        self.mid_z[i] = 0.5 * (support[2] + swing[2])
        # mean foot yaw (circular mean of two angles)
        self.heading[i] = math.atan2(math.sin(support[3]) + math.sin(swing[3]),
                                     math.cos(support[3]) + math.cos(swing[3]))
        self.active[i] = True
        bucket = self.bucket_of(self.mid_x[i], self.mid_y[i])
        self.bucket_next[i] = self.bucket_head[bucket]
        self.bucket_head[bucket] = i
        self.count = i + 1
        return i

    def __len__(self) -> int:
        return self.count

    def arrays(self) -> tuple[Any, ...]:
        """The arrays the compiled searches grow in place (``astar_kernels`` ``tree``)."""
        return (self.support, self.swing, self.support_left, self.parent, self.depth, self.apex,
                self.cost, self.mid_x, self.mid_y, self.mid_z, self.heading, self.active,
                self.bucket_head, self.bucket_next, self.index_geometry, *self.index_shape)

    def path_to(self, vertex: int) -> list[int]:
        """Vertex indices from the root to ``vertex``."""
        path = []
        while vertex >= 0:
            path.append(vertex)
            vertex = int(self.parent[vertex])
        return path[::-1]

    def stance(self, vertex: int) -> Stance:
        """The stance at ``vertex``."""
        sup = FootPose(*map(float, self.support[vertex]))
        swg = FootPose(*map(float, self.swing[vertex]))
        if self.support_left[vertex]:
            return Stance(left=sup, right=swg, support="left")
        return Stance(left=swg, right=sup, support="right")

    def edges(self) -> np.ndarray:
        """Midpoint segments [count-1, 2, 3] parent -> child, for visualisation."""
        child = np.arange(1, self.count)
        child = child[self.parent[child] >= 0]
        par = self.parent[child]
        mids = np.stack([self.mid_x[:self.count], self.mid_y[:self.count],
                         self.mid_z[:self.count]], axis=1)
        return np.stack([mids[par], mids[child]], axis=1)


@dataclass
class PlanStats:
    """How the search went: iterations, tree size, wall time, rejections by requirement.

    ``history`` lists each better plan as it was found: (time [ms], iterations
    and expansions done, steps, cost). ``capped``: the wall-clock safety cap cut
    the search (the plan then depends on the machine's speed); ``optimal``: the
    anytime search proved no cheaper plan exists (up to the A* state quantum).
    """

    iterations: int = 0
    tree_size: int = 0
    time_ms: float = 0.0
    rejections: dict[str, int] = field(default_factory=dict)
    algorithm: str = "rrt"
    runs: int = 1
    history: list[tuple[float, int, int, float]] = field(default_factory=list)
    reused: int = 0  # vertices carried over by a replan
    capped: bool = False
    optimal: bool = False
    lower_bound: float = 0.0  # A* stopped by its expansion limit: no plan is cheaper


@dataclass
class PlanResult:
    """A footstep plan (or why there is none).

    Attributes:
        status: "ok" or "failed".
        reason: Why it failed (None when ok).
        start: The stance the plan starts from.
        goal: The goal region.
        footsteps: Steps in execution order (each moves the named foot from its last pose).
        tree: The search tree (for visualisation and replanning).
        vertices: Tree vertices of the plan, root first (len(footsteps) + 1).
        stats: Iterations, tree size, time.
    """

    status: str
    reason: str | None
    start: Stance
    goal: Goal
    footsteps: list[Footstep]
    tree: Tree
    vertices: list[int]
    stats: PlanStats

    @property
    def ok(self) -> bool:
        """Whether a plan was found."""
        return self.status == "ok"

    def stance_after(self, steps: int) -> Stance:
        """The double-support stance after the first ``steps`` footsteps."""
        if not 0 <= steps <= len(self.footsteps):
            raise IndexError(f"steps: must be in [0, {len(self.footsteps)}], got {steps}")
        left, right = self.start.left, self.start.right
        support = self.start.support
        for step in self.footsteps[:steps]:
            if step.side == "left":
                left = step.foot_pose()
            else:
                right = step.foot_pose()
            support = step.side
        return Stance(left=left, right=right, support=support)


__all__ = ["FootPose", "Footstep", "Goal", "PlanResult", "PlanStats", "Stance", "Tree"]
