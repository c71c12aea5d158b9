"""Where to walk when the goal is not on the known map yet: the frontier nearest to it.

A NAO's camera sees about 0.2-1.1 m ahead; a goal 3 m away, behind a platform or
to the side, lies in cells nobody has seen. The footstep planner plans only on
known cells, so the daemon walks towards the goal in stages: each stage plans to
the known place from which the goal looks nearest, walks, and plans again as new
cells come in.

"Nearest" is the length of the shortest way to the goal over a coarse grid
(:func:`distance_to_goal`): cells nobody has seen are taken as walkable (the
optimism of frontier exploration), a known cell whose heights spread more than a
step, or a move between known cells that climbs more than a step, is not. So a
platform too tall to step on is walked around, not faced, and the staging point
is the known cell with the shortest such way left (:func:`staging_point`).

Pure: numpy in, numpy out.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import dijkstra

from protocol.mapfile import GridMap


@dataclass(frozen=True)
class DistanceField:
    """Shortest way to the goal [m] from each coarse cell (inf: no way), and which are known.

    Attributes:
        distance: [ny, nx] metres to the goal; inf where it cannot be reached.
        known: [ny, nx] cells measured and walkable (not spread over more than a step).
        dense: [ny, nx] known cells nearly every map cell of which is measured (a foot
            needs its whole sole on measured cells: R2).
        origin: World (x, y) [m] of the outer corner of cell [0, 0].
        cell: Coarse cell edge [m].
        known_graph: The coarse cells' moves that stay on known, walkable cells.
    """

    distance: np.ndarray
    known: np.ndarray
    dense: np.ndarray
    origin: np.ndarray
    cell: float
    known_graph: csr_matrix  # moves between known walkable cells (for the robot's side)

    def at(self, x: float, y: float) -> float:
        """Distance to the goal from the cell holding (x, y) [m] (inf off the field)."""
        ix = math.floor((x - self.origin[0]) / self.cell)
        iy = math.floor((y - self.origin[1]) / self.cell)
        ny, nx = self.distance.shape
        if not (0 <= ix < nx and 0 <= iy < ny):
            return math.inf
        return float(self.distance[iy, ix])

    def centre(self, iy: int, ix: int) -> tuple[float, float]:
        """World (x, y) [m] of a coarse cell's centre."""
        return (float(self.origin[0] + (ix + 0.5) * self.cell),
                float(self.origin[1] + (iy + 0.5) * self.cell))


def _coarse_heights(grid: GridMap, cell: float, origin: np.ndarray, shape: tuple[int, int],
                    min_known: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per coarse cell: known, median height and height spread [m], fraction measured.

    Known: at least ``min_known`` of its map cells measured.
    """
    ny, nx = shape
    k = max(1, round(cell / grid.resolution))
    elevation = np.asarray(grid.elevation, dtype=np.float64)
    # place the fine map into the coarse field's fine raster (NaN outside it)
    offset = np.round((grid.origin - origin) / grid.resolution).astype(np.int64)
    fine = np.full((ny * k, nx * k), np.nan)
    fy, fx = elevation.shape
    y0, x0 = int(offset[1]), int(offset[0])
    ys, xs = max(0, y0), max(0, x0)
    ye, xe = min(ny * k, y0 + fy), min(nx * k, x0 + fx)
    if ye > ys and xe > xs:
        fine[ys:ye, xs:xe] = elevation[ys - y0:ye - y0, xs - x0:xe - x0]
    blocks = fine.reshape(ny, k, nx, k).transpose(0, 2, 1, 3).reshape(ny, nx, k * k)
    count = np.isfinite(blocks).sum(axis=2)
    known = count >= min_known * k * k
    with warnings.catch_warnings():  # all-NaN blocks (unknown cells) are expected
        warnings.simplefilter("ignore", RuntimeWarning)
        median = np.nanmedian(blocks, axis=2)
        spread = np.nanmax(blocks, axis=2) - np.nanmin(blocks, axis=2)
    return (known, np.where(known, median, np.nan), np.where(known, spread, np.nan),
            count / (k * k))


def distance_to_goal(grid: GridMap, goal_x: float, goal_y: float, step_height: float,
                     cell: float = 0.05, min_known: float = 0.6, dense: float = 0.95,
                     margin: float = 0.5) -> DistanceField:
    """The shortest way from every coarse cell to the goal over the map, unknown = walkable.

    Args:
        grid: The elevation map (NaN = unknown).
        goal_x: Goal x [m], world; it may lie off the map (the field is grown to hold it).
        goal_y: Goal y [m].
        step_height: The highest step the robot takes [m] (the planner's R1 ``dz_max``).
        cell: Coarse cell edge [m].
        min_known: Fraction of a coarse cell's map cells that must be measured for the
            cell to count as known.
        dense: Fraction measured for a known cell to be a place to stand (staging).
        margin: Unknown border [m] kept around the map and the goal.
    """
    res = grid.resolution
    ny_f, nx_f = grid.elevation.shape
    lo = np.minimum(grid.origin, [goal_x - margin, goal_y - margin]) - margin
    hi = np.maximum(grid.origin + res * np.array([nx_f, ny_f]), [goal_x + margin,
                                                                 goal_y + margin]) + margin
    # the coarse field's corner on the map's own raster, so its blocks hold whole cells
    k = max(1, round(cell / res))
    cell = k * res
    origin = grid.origin + np.floor((lo - grid.origin) / cell) * cell
    nx = int(math.ceil((hi[0] - origin[0]) / cell))
    ny = int(math.ceil((hi[1] - origin[1]) / cell))
    known, height, spread, measured = _coarse_heights(grid, cell, origin, (ny, nx), min_known)
    blocked = known & (spread > step_height)
    index = np.arange(ny * nx).reshape(ny, nx)
    rows, cols, weights, on_known = [], [], [], []
    for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a = index[0:ny - dy, max(0, -dx):nx - max(0, dx)].ravel()
        b = index[dy:ny, max(0, dx):nx + min(0, dx)].ravel()
        both = known.ravel()[a] & known.ravel()[b]
        climb = np.abs(height.ravel()[a] - height.ravel()[b])
        ok = ~(blocked.ravel()[a] | blocked.ravel()[b]) & ~(both & (climb > step_height))
        rows.append(a[ok])
        cols.append(b[ok])
        weights.append(np.full(int(ok.sum()), cell * math.hypot(dx, dy)))
        on_known.append(both[ok])
    r, c, w = np.concatenate(rows), np.concatenate(cols), np.concatenate(weights)
    size = ny * nx
    graph = coo_matrix((w, (r, c)), shape=(size, size)).tocsr()
    gx = min(nx - 1, max(0, math.floor((goal_x - origin[0]) / cell)))
    gy = min(ny - 1, max(0, math.floor((goal_y - origin[1]) / cell)))
    distance = dijkstra(graph, directed=False, indices=int(index[gy, gx]))
    kept = np.concatenate(on_known)
    known_graph = coo_matrix((w[kept], (r[kept], c[kept])), shape=(size, size)).tocsr()
    walkable = known & ~blocked
    return DistanceField(distance.reshape(ny, nx), walkable, walkable & (measured >= dense),
                         origin, cell, known_graph)


def staging_point(field: DistanceField, robot_x: float, robot_y: float,
                  reach: float = 1.5, clearance: int = 2,
                  excluded: list[tuple[float, float]] | None = None,
                  spacing: float = 0.3) -> tuple[float, float] | None:
    """The known place within ``reach`` [m] of the robot with the shortest way left to the goal.

    A candidate cell and its ``clearance`` ring of neighbours must all be densely
    known and walkable (room for both feet, every sole cell measured), and the
    robot must get there over known walkable cells (not over the top of a platform
    it cannot climb). Places within ``spacing`` [m] of an ``excluded`` one (tried
    already) are left out. None when no such place is nearer to the goal than
    where the robot stands.
    """
    known = field.dense
    ny, nx = known.shape
    ok = known.copy()
    for dy in range(-clearance, clearance + 1):
        for dx in range(-clearance, clearance + 1):
            shifted = np.zeros_like(known)
            ys = slice(max(0, dy), ny + min(0, dy))
            yd = slice(max(0, -dy), ny + min(0, -dy))
            xs = slice(max(0, dx), nx + min(0, dx))
            xd = slice(max(0, -dx), nx + min(0, -dx))
            shifted[yd, xd] = known[ys, xs]
            ok &= shifted
    iy, ix = np.mgrid[0:ny, 0:nx]
    cx = field.origin[0] + (ix + 0.5) * field.cell
    cy = field.origin[1] + (iy + 0.5) * field.cell
    ok &= np.hypot(cx - robot_x, cy - robot_y) <= reach
    ok &= np.isfinite(field.distance)
    for ex, ey in excluded or ():
        ok &= np.hypot(cx - ex, cy - ey) > spacing
    rx = min(nx - 1, max(0, math.floor((robot_x - field.origin[0]) / field.cell)))
    ry = min(ny - 1, max(0, math.floor((robot_y - field.origin[1]) / field.cell)))
    walk = dijkstra(field.known_graph, directed=False, indices=int(ry * nx + rx),
                    limit=2.0 * reach)
    ok &= np.isfinite(walk.reshape(ny, nx))
    if not ok.any():
        return None
    here = field.at(robot_x, robot_y)
    scores = np.where(ok, field.distance, np.inf)
    best = np.unravel_index(int(np.argmin(scores)), scores.shape)
    if not scores[best] < here - field.cell:
        return None
    return field.centre(int(best[0]), int(best[1]))


__all__ = ["DistanceField", "distance_to_goal", "staging_point"]
