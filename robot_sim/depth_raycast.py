"""Depth images by ray casting convex solids: the World of Stairs' boxes and NAO's shapes.

The scene is a set of convex solids (:class:`robot_sim.convex_scene.ConvexScene`),
which covers everything a World of Stairs holds: the floor is a half-space,
each patch a box, and NAO's collision shapes are boxes, spheres and convex
hulls (pybullet turns a URDF cylinder into the hull of 64 points).

One ray per pixel, through the pixel centre (integer pixel coordinates, as the
GL reference samples them): ``p = z (x, y, 1)`` in the optical frame with
``x = (u - cx) / fx``, ``y = (v - cy) / fy``, so the ray parameter is the
z-depth itself. A solid is seen where the ray enters it at a depth in
``[near, far]``; a solid the ray starts inside of, or enters nearer than
``near``, is not seen there (the near plane clips it away), and nothing is
seen beyond ``far`` (``inf``). Solids within ``near`` of the lens (the
camera's own housing, the head it sits on) are not drawn at all. Each solid
is only tested on the pixels of its image rectangle (the bounding rectangle
of its projected bounding points), so the cost is about the image area the
solids cover, not pixels times solids.

Two paths that compute the same image (up to float rounding):

* :func:`cast_depth` with ``backend="numpy"``: the readable reference, one
  vectorised pass per solid over its rectangle;
* ``backend="jit"`` (default): a numba kernel, parallel over image rows,
  compiled once and cached on disk (:func:`warm_up` compiles or loads it).

The scene itself (its solids, how they are built, posed, joined and pruned)
is :mod:`robot_sim.convex_scene`. All functions are pure: arrays in, arrays out.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from robot_sim.convex_scene import (
    CUBE_CORNERS,
    ConvexScene,
    box,
    concatenate,
    half_space,
    sphere,
    without_redundant_planes,
    without_the_lens_mount,
)

BACKENDS = ("jit", "numpy")
# -- image rectangles ---------------------------------------------------------------------


def image_rectangles(scene: ConvexScene, width: int, height: int, fx: float, fy: float,
                     cx: float, cy: float, near: float, far: float,
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Pixel rectangles (u0, u1, v0, v1), inclusive, of every polytope and sphere.

    ``scene`` is in the optical frame. A rectangle bounds the projection of
    the solid's part beyond the near plane (its bounding points clipped at
    ``z = near``); a solid wholly nearer than ``near``, farther than ``far`` or
    beside the image gets an empty rectangle (u0 > u1), a half-space the
    whole image.
    """
    full = np.array([0, width - 1, 0, height - 1], dtype=np.int64)
    empty = np.array([1, 0, 1, 0], dtype=np.int64)

    def rect(points: np.ndarray) -> np.ndarray:
        z = points[:, 2]
        if z.max() < near or z.min() > far:
            return empty
        if z.min() < near:  # keep the part beyond the near plane: clip every segment
            behind, ahead = points[z < near], points[z >= near]
            zb, za = behind[:, 2][:, None], ahead[:, 2][None, :]
            s = ((near - zb) / (za - zb))[..., None]
            cut = behind[:, None, :] + s * (ahead[None, :, :] - behind[:, None, :])
            points = np.concatenate([ahead, cut.reshape(-1, 3)])
            z = points[:, 2]
        u = fx * points[:, 0] / z + cx
        v = fy * points[:, 1] / z + cy
        if u.max() < 0 or u.min() > width - 1 or v.max() < 0 or v.min() > height - 1:
            return empty
        out = np.array([np.floor(u.min()), np.ceil(u.max()), np.floor(v.min()),
                        np.ceil(v.max())])
        return np.clip(out, 0, [width - 1, width - 1, height - 1, height - 1]).astype(np.int64)

    polys = np.empty((scene.polytope_count, 4), dtype=np.int64)
    for k in range(scene.polytope_count):
        a, b = scene.vertex_starts[k], scene.vertex_starts[k + 1]
        if scene.plane_starts[k] == scene.plane_starts[k + 1]:
            polys[k] = empty  # no planes left: the camera is inside it
        else:
            polys[k] = full if a == b else rect(scene.vertices[a:b])
    spheres = np.empty((len(scene.sphere_radii), 4), dtype=np.int64)
    for s, (c, r) in enumerate(zip(scene.sphere_centers, scene.sphere_radii, strict=True)):
        spheres[s] = rect(c + r * CUBE_CORNERS)  # the ball's bounding cube
    return polys, spheres


@njit(cache=True)
def _rectangle_jit(points: np.ndarray, width: int, height: int, fx: float, fy: float,
                   cx: float, cy: float, near: float, far: float,
                   out: np.ndarray) -> None:  # pragma: no cover - jit
    """``image_rectangles``' rectangle of one solid's bounding points, in numba."""
    n = points.shape[0]
    z_min = np.inf
    z_max = -np.inf
    for i in range(n):
        z_min = min(z_min, points[i, 2])
        z_max = max(z_max, points[i, 2])
    out[0], out[1], out[2], out[3] = 1, 0, 1, 0
    if z_max < near or z_min > far:
        return
    u_min = v_min = np.inf
    u_max = v_max = -np.inf
    for i in range(n):
        for j in range(n):  # the point itself if beyond the near plane, else its cuts
            if points[i, 2] >= near:
                x, y, z = points[i, 0], points[i, 1], points[i, 2]
            elif points[j, 2] >= near:
                s = (near - points[i, 2]) / (points[j, 2] - points[i, 2])
                x = points[i, 0] + s * (points[j, 0] - points[i, 0])
                y = points[i, 1] + s * (points[j, 1] - points[i, 1])
                z = points[i, 2] + s * (points[j, 2] - points[i, 2])
            else:
                continue
            u = fx * x / z + cx
            v = fy * y / z + cy
            u_min = min(u_min, u)
            u_max = max(u_max, u)
            v_min = min(v_min, v)
            v_max = max(v_max, v)
            if points[i, 2] >= near:
                break
    if u_max < 0 or u_min > width - 1 or v_max < 0 or v_min > height - 1:
        return
    out[0] = min(max(math.floor(u_min), 0), width - 1)
    out[1] = min(max(math.ceil(u_max), 0), width - 1)
    out[2] = min(max(math.floor(v_min), 0), height - 1)
    out[3] = min(max(math.ceil(v_max), 0), height - 1)


@njit(cache=True)
def _rectangles_jit(vertices: np.ndarray, vertex_starts: np.ndarray, plane_starts: np.ndarray,
                    centers: np.ndarray, radii: np.ndarray, cube: np.ndarray, width: int,
                    height: int, fx: float, fy: float, cx: float, cy: float, near: float,
                    far: float, polys: np.ndarray,
                    spheres: np.ndarray) -> None:  # pragma: no cover - jit
    """Numba twin of :func:`image_rectangles` (the same rectangles, without Python's cost)."""
    for k in range(polys.shape[0]):
        if plane_starts[k] == plane_starts[k + 1]:
            polys[k, 0], polys[k, 1], polys[k, 2], polys[k, 3] = 1, 0, 1, 0
        elif vertex_starts[k] == vertex_starts[k + 1]:
            polys[k, 0], polys[k, 1], polys[k, 2], polys[k, 3] = 0, width - 1, 0, height - 1
        else:
            _rectangle_jit(vertices[vertex_starts[k]:vertex_starts[k + 1]], width, height, fx,
                           fy, cx, cy, near, far, polys[k])
    points = np.empty((8, 3))
    for s in range(spheres.shape[0]):
        for i in range(8):
            for c in range(3):
                points[i, c] = centers[s, c] + radii[s] * cube[i, c]
        _rectangle_jit(points, width, height, fx, fy, cx, cy, near, far, spheres[s])


def frustum_corners(width: int, height: int, fx: float, fy: float, cx: float, cy: float,
                    near: float, far: float) -> np.ndarray:
    """The 8 corners (optical frame) of the pixel rays' frustum between ``near`` and ``far``."""
    x = (np.array([0.0, width - 1.0]) - cx) / fx
    y = (np.array([0.0, height - 1.0]) - cy) / fy
    return np.array([[xi * z, yi * z, z] for z in (near, far) for xi in x for yi in y])


# -- the two casting paths ----------------------------------------------------------------


def cast_depth(scene: ConvexScene, width: int, height: int, fx: float, fy: float, cx: float,
               cy: float, near: float, far: float, backend: str = "jit") -> np.ndarray:
    """Z-depth image [m] (float64, (height, width), ``inf`` = no return) of ``scene``.

    ``scene`` is in the optical frame (z forward, x right, y down). Solids
    within ``near`` of the lens are its mount and not drawn
    (:func:`without_the_lens_mount`).
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    scene = without_redundant_planes(without_the_lens_mount(scene, near),
                                     frustum_corners(width, height, fx, fy, cx, cy, near, far))
    if backend == "numpy":
        polys, spheres = image_rectangles(scene, width, height, fx, fy, cx, cy, near, far)
        z = _cast_numpy(scene, polys, spheres, width, height, fx, fy, cx, cy, near, far)
        z[z >= far] = np.inf
        return z
    f64, i64 = np.float64, np.int64
    normals = np.ascontiguousarray(scene.plane_normals, dtype=f64)
    offsets = np.ascontiguousarray(scene.plane_offsets, dtype=f64)
    starts = np.ascontiguousarray(scene.plane_starts, dtype=i64)
    centers = np.ascontiguousarray(scene.sphere_centers, dtype=f64)
    radii = np.ascontiguousarray(scene.sphere_radii, dtype=f64)
    polys = np.empty((scene.polytope_count, 4), dtype=i64)
    spheres = np.empty((len(radii), 4), dtype=i64)
    _rectangles_jit(np.ascontiguousarray(scene.vertices, dtype=f64),
                    np.ascontiguousarray(scene.vertex_starts, dtype=i64), starts, centers, radii,
                    CUBE_CORNERS, int(width), int(height), float(fx), float(fy), float(cx),
                    float(cy), float(near), float(far), polys, spheres)
    z = np.empty((height, width), dtype=f64)
    _cast_rows(normals, offsets, starts, polys, centers, radii, spheres, float(fx), float(fy),
               float(cx), float(cy), float(near), float(far), z)
    return z


def _cast_numpy(scene: ConvexScene, polys: np.ndarray, spheres: np.ndarray, width: int,
                height: int, fx: float, fy: float, cx: float, cy: float, near: float,
                far: float) -> np.ndarray:
    """Reference path: per solid, every pixel of its rectangle at once."""
    z = np.full((height, width), far, dtype=np.float64)
    for k in range(scene.polytope_count):
        u0, u1, v0, v1 = polys[k]
        if u0 > u1 or v0 > v1:
            continue
        x = (np.arange(u0, u1 + 1) - cx) / fx
        y = (np.arange(v0, v1 + 1) - cy) / fy
        window = z[v0:v1 + 1, u0:u1 + 1]
        t_in = np.full(window.shape, -np.inf)
        t_out = window.copy()  # nothing behind what is already seen matters
        for p in range(scene.plane_starts[k], scene.plane_starts[k + 1]):
            n, d = scene.plane_normals[p], scene.plane_offsets[p]
            denom = n[0] * x[None, :] + (n[1] * y[:, None] + n[2])  # n . ray direction
            with np.errstate(divide="ignore", invalid="ignore"):
                t = -d / denom
            t_in = np.where(denom < 0.0, np.maximum(t_in, t), t_in)  # entering this side
            t_out = np.where(denom > 0.0, np.minimum(t_out, t), t_out)  # leaving it
            if d > 0.0:  # a ray parallel to a face outside of it misses
                t_in = np.where(denom == 0.0, np.inf, t_in)
        seen = (t_in <= t_out) & (t_in >= near)
        window[seen] = t_in[seen]
    for s in range(len(scene.sphere_radii)):
        u0, u1, v0, v1 = spheres[s]
        if u0 > u1 or v0 > v1:
            continue
        x = ((np.arange(u0, u1 + 1) - cx) / fx)[None, :]
        y = ((np.arange(v0, v1 + 1) - cy) / fy)[:, None]
        c = scene.sphere_centers[s]
        r = scene.sphere_radii[s]
        a = x * x + y * y + 1.0  # |ray direction|^2
        b = x * c[0] + (y * c[1] + c[2])  # direction . centre
        disc = b * b - a * (c @ c - r * r)
        with np.errstate(invalid="ignore"):
            t = (b - np.sqrt(disc)) / a  # nearer root: where the ray enters
        window = z[v0:v1 + 1, u0:u1 + 1]
        seen = (disc >= 0.0) & (t >= near) & (t < window)
        window[seen] = t[seen]
    return z


@njit(parallel=True, cache=True, error_model="numpy")  # IEEE division: inf, no raise
def _cast_rows(normals: np.ndarray, offsets: np.ndarray, starts: np.ndarray,
               polys: np.ndarray, centers: np.ndarray, radii: np.ndarray,
               spheres: np.ndarray, fx: float, fy: float, cx: float, cy: float,
               near: float, far: float, z: np.ndarray) -> None:  # pragma: no cover - jit
    """Numba path: rows in parallel; each solid on its rectangle's span of the row.

    The loops over a span have no branches (selects only) so that they
    vectorise; the plane loop is outside them for the same reason.
    """
    height, width = z.shape
    xs = np.empty(width)
    for u in range(width):
        xs[u] = (u - cx) / fx
    for v in prange(height):
        y = (v - cy) / fy
        row = z[v]
        row[:] = far
        t_in_row = np.empty(width)
        t_out_row = np.empty(width)
        for k in range(polys.shape[0]):
            if v < polys[k, 2] or v > polys[k, 3]:
                continue
            # slices indexed from 0: no negative-index wraparound, so the loops vectorise
            x = xs[polys[k, 0]:polys[k, 1] + 1]
            seen = row[polys[k, 0]:polys[k, 1] + 1]
            t_in = t_in_row[:x.shape[0]]
            t_out = t_out_row[:x.shape[0]]
            for j in range(x.shape[0]):
                t_in[j] = -np.inf
                t_out[j] = seen[j]  # nothing behind what is already seen matters
            for p in range(starts[k], starts[k + 1]):
                nx = normals[p, 0]
                row_term = normals[p, 1] * y + normals[p, 2]  # n . direction = nx x + this
                off = offsets[p]
                for j in range(x.shape[0]):
                    denom = nx * x[j] + row_term
                    t = -off / denom  # the ray crosses the plane at depth t
                    a = t_in[j]
                    b = t_out[j]
                    t_in[j] = t if (denom < 0.0) & (t > a) else a  # entering this side
                    t_out[j] = t if (denom > 0.0) & (t < b) else b  # leaving it
                    if (denom == 0.0) & (off > 0.0):  # parallel to the face, outside it
                        t_in[j] = np.inf
            for j in range(x.shape[0]):
                hit = (t_in[j] <= t_out[j]) & (t_in[j] >= near)
                seen[j] = t_in[j] if hit else seen[j]
        for s in range(radii.shape[0]):
            if v < spheres[s, 2] or v > spheres[s, 3]:
                continue
            x = xs[spheres[s, 0]:spheres[s, 1] + 1]
            seen = row[spheres[s, 0]:spheres[s, 1] + 1]
            c0 = centers[s, 0]
            c1 = centers[s, 1]
            c2 = centers[s, 2]
            cc = c0 * c0 + c1 * c1 + c2 * c2 - radii[s] * radii[s]
            for j in range(x.shape[0]):
                a = x[j] * x[j] + y * y + 1.0  # |direction|^2
                b = x[j] * c0 + (y * c1 + c2)  # direction . centre
                disc = b * b - a * cc
                t = (b - np.sqrt(max(disc, 0.0))) / a  # nearer root: where the ray enters
                hit = (disc >= 0.0) & (t >= near) & (t < seen[j])
                seen[j] = t if hit else seen[j]
        for u in range(width):  # nothing nearer than far: no return
            row[u] = np.inf if row[u] >= far else row[u]


def warm_up() -> None:
    """Compile (or load from the on-disk cache) the numba kernel, so no frame pays for it."""
    scene = concatenate([half_space([0.0, 0.0, -1.0], 1.0), box([0.1, 0.1, 0.1], None,
                                                                 [0.0, 0.0, 0.5]),
                         sphere([0.2, 0.0, 0.8], 0.05)])
    cast_depth(scene, 4, 3, 2.0, 2.0, 1.5, 1.0, 0.05, 6.0, backend="jit")
