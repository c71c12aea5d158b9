"""Convex solids in one frame, as the depth ray caster takes them (:mod:`robot_sim.depth_raycast`).

A scene is a set of convex solids, which covers everything a World of Stairs
holds: the floor is a half-space, each patch a box, and NAO's collision shapes
are boxes, spheres and convex hulls. A polytope is an intersection of
half-spaces ``n . p + d <= 0`` (outward unit normal ``n``) with the points it
is the hull of (to bound its image); a sphere is a centre and a radius. Here:
the record, its builders (:func:`box`, :func:`half_space`, :func:`sphere`,
:func:`polytope`, :func:`convex_hull`), joining scenes and moving them to
another frame, and pruning what a camera cannot see (its own mount, planes no
ray of the frustum crosses). All functions are pure: arrays in, arrays out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

CUBE_CORNERS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)],
                 dtype=np.float64)  # corners of the cube [-1, 1]^3


@dataclass(frozen=True)
class ConvexScene:
    """Convex solids in one frame (the world's, or a camera's optical frame).

    Attributes:
        plane_normals: (P, 3) outward unit normals of all polytopes' half-spaces.
        plane_offsets: (P,) offsets ``d`` [m]: inside is ``n . p + d <= 0``.
        plane_starts: (K + 1,) polytope k owns planes ``plane_starts[k]:plane_starts[k+1]``.
        vertices: (V, 3) points [m] whose convex hull bounds each polytope (for its
            image rectangle).
        vertex_starts: (K + 1,) polytope k's bounding points; none = unbounded
            (a half-space: tested on every pixel).
        sphere_centers: (S, 3) [m].
        sphere_radii: (S,) [m].
    """

    plane_normals: np.ndarray
    plane_offsets: np.ndarray
    plane_starts: np.ndarray
    vertices: np.ndarray
    vertex_starts: np.ndarray
    sphere_centers: np.ndarray
    sphere_radii: np.ndarray

    @property
    def polytope_count(self) -> int:
        """Number of polytopes (K)."""
        return len(self.plane_starts) - 1

    def transformed(self, rotation: np.ndarray, translation: np.ndarray) -> ConvexScene:
        """The scene in another frame: every point p becomes ``rotation @ p + translation``."""
        r = np.asarray(rotation, dtype=np.float64)
        t = np.asarray(translation, dtype=np.float64)
        normals = self.plane_normals @ r.T
        return ConvexScene(
            plane_normals=normals, plane_offsets=self.plane_offsets - normals @ t,
            plane_starts=self.plane_starts, vertices=self.vertices @ r.T + t,
            vertex_starts=self.vertex_starts, sphere_centers=self.sphere_centers @ r.T + t,
            sphere_radii=self.sphere_radii)


def empty_scene() -> ConvexScene:
    """A scene without solids."""
    return ConvexScene(np.zeros((0, 3)), np.zeros(0), np.zeros(1, dtype=np.int64),
                       np.zeros((0, 3)), np.zeros(1, dtype=np.int64), np.zeros((0, 3)),
                       np.zeros(0))


def concatenate(scenes: list[ConvexScene]) -> ConvexScene:
    """One scene holding every solid of ``scenes`` (in the same frame)."""
    scenes = [s for s in scenes if s.polytope_count or len(s.sphere_radii)]
    if not scenes:
        return empty_scene()

    def starts(parts: list[np.ndarray]) -> np.ndarray:
        out = [np.zeros(1, dtype=np.int64)]
        base = 0
        for part in parts:
            out.append(part[1:] + base)
            base += int(part[-1])
        return np.concatenate(out).astype(np.int64)

    return ConvexScene(
        plane_normals=np.concatenate([s.plane_normals for s in scenes]),
        plane_offsets=np.concatenate([s.plane_offsets for s in scenes]),
        plane_starts=starts([s.plane_starts for s in scenes]),
        vertices=np.concatenate([s.vertices for s in scenes]),
        vertex_starts=starts([s.vertex_starts for s in scenes]),
        sphere_centers=np.concatenate([s.sphere_centers for s in scenes]),
        sphere_radii=np.concatenate([s.sphere_radii for s in scenes]))


def box(half_extents: np.ndarray | list[float], rotation: np.ndarray | None = None,
        center: np.ndarray | list[float] | None = None) -> ConvexScene:
    """A box of ``half_extents`` [m] along its axes, posed by ``rotation`` and ``center``."""
    h = np.asarray(half_extents, dtype=np.float64)
    axes = np.eye(3)
    normals = np.concatenate([axes, -axes])
    offsets = -np.concatenate([h, h])
    corners = CUBE_CORNERS * h
    local = ConvexScene(normals, offsets, np.array([0, 6], dtype=np.int64), corners,
                        np.array([0, 8], dtype=np.int64), np.zeros((0, 3)), np.zeros(0))
    return _posed(local, rotation, center)


def half_space(normal: np.ndarray | list[float], offset: float = 0.0) -> ConvexScene:
    """The solid ``normal . p + offset <= 0`` (a floor: normal (0, 0, 1), offset 0)."""
    n = np.asarray(normal, dtype=np.float64)
    norm = float(np.linalg.norm(n))
    return ConvexScene(n[None, :] / norm, np.array([offset / norm]),
                       np.array([0, 1], dtype=np.int64), np.zeros((0, 3)),
                       np.zeros(2, dtype=np.int64), np.zeros((0, 3)), np.zeros(0))


def sphere(center: np.ndarray | list[float], radius: float) -> ConvexScene:
    """A ball of ``radius`` [m] around ``center``."""
    return ConvexScene(np.zeros((0, 3)), np.zeros(0), np.zeros(1, dtype=np.int64),
                       np.zeros((0, 3)), np.zeros(1, dtype=np.int64),
                       np.asarray(center, dtype=np.float64).reshape(1, 3),
                       np.array([float(radius)]))


def polytope(normals: np.ndarray, offsets: np.ndarray, vertices: np.ndarray,
             rotation: np.ndarray | None = None,
             center: np.ndarray | list[float] | None = None) -> ConvexScene:
    """A bounded polytope from its half-spaces and the points it is the hull of."""
    n = np.asarray(normals, dtype=np.float64)
    v = np.asarray(vertices, dtype=np.float64)
    local = ConvexScene(n, np.asarray(offsets, dtype=np.float64),
                        np.array([0, len(n)], dtype=np.int64), v,
                        np.array([0, len(v)], dtype=np.int64), np.zeros((0, 3)), np.zeros(0))
    return _posed(local, rotation, center)


def _posed(local: ConvexScene, rotation: np.ndarray | None,
           center: np.ndarray | list[float] | None) -> ConvexScene:
    r = np.eye(3) if rotation is None else np.asarray(rotation, dtype=np.float64)
    t = np.zeros(3) if center is None else np.asarray(center, dtype=np.float64)
    return local.transformed(r, t)


def convex_hull(points: np.ndarray) -> ConvexScene:
    """The convex hull of ``points`` (N, 3) [m] as a polytope (coplanar facets merged)."""
    from scipy.spatial import ConvexHull  # a set-up step, not per frame

    pts = np.asarray(points, dtype=np.float64)
    hull = ConvexHull(pts)
    # qhull triangulates each face: keep one plane per distinct (normal, offset)
    eq = hull.equations
    scale = max(1e-9, float(np.abs(pts).max()))
    key = np.round(np.column_stack([eq[:, :3], eq[:, 3] / scale]), 9)
    _, first = np.unique(key, axis=0, return_index=True)
    planes = eq[np.sort(first)]
    return polytope(planes[:, :3], planes[:, 3], pts[hull.vertices])


def without_the_lens_mount(scene: ConvexScene, reach: float) -> ConvexScene:
    """The scene without the solids within ``reach`` [m] of the lens (the optical centre).

    A camera does not see the body it is mounted on: the Xtion's own housing
    holds the lens, and NAO's head sphere (a collision stand-in for the head)
    reaches 2.5 cm below it, into the lower half of the view; a real Xtion on
    NAO's head sees past both. A polytope counts as within reach when its
    farthest face plane is (a lower bound of its distance, so a corner up to
    sqrt(3) reach away may count too); a ball when its surface is.
    """
    counts = np.diff(scene.plane_starts)
    planes_far = np.full(len(counts), np.inf)  # a polytope without planes is never near
    owned = counts > 0
    if owned.any():  # the offsets are the lens' signed distances to the face planes
        planes_far[owned] = np.maximum.reduceat(scene.plane_offsets,
                                                scene.plane_starts[:-1][owned])
    near_polytopes = planes_far < reach
    near_spheres = np.linalg.norm(scene.sphere_centers, axis=1) - scene.sphere_radii < reach
    if not near_polytopes.any() and not near_spheres.any():
        return scene
    keep = np.repeat(~near_polytopes, counts)
    kept_before = np.concatenate([[0], np.cumsum(keep)]).astype(np.int64)
    return ConvexScene(
        plane_normals=scene.plane_normals[keep], plane_offsets=scene.plane_offsets[keep],
        plane_starts=kept_before[scene.plane_starts], vertices=scene.vertices,
        vertex_starts=scene.vertex_starts, sphere_centers=scene.sphere_centers[~near_spheres],
        sphere_radii=scene.sphere_radii[~near_spheres])


def without_redundant_planes(scene: ConvexScene, corners: np.ndarray) -> ConvexScene:
    """The scene without the planes that cannot matter to a ray of the frustum.

    A half-space that holds the whole frustum (its ``corners``) is crossed by
    no pixel ray between near and far: it neither starts nor ends a visible
    stretch of its polytope, so dropping it leaves every pixel as it was (a
    100 m floor slab keeps 2 of its 6 faces). A polytope left without planes
    holds the whole frustum (the camera is inside it) and is never seen.
    """
    inside = (scene.plane_normals @ corners.T + scene.plane_offsets[:, None] <= 0.0).all(axis=1)
    if not inside.any():
        return scene
    keep = ~inside
    kept_before = np.concatenate([[0], np.cumsum(keep)]).astype(np.int64)
    return ConvexScene(
        plane_normals=scene.plane_normals[keep], plane_offsets=scene.plane_offsets[keep],
        plane_starts=kept_before[scene.plane_starts], vertices=scene.vertices,
        vertex_starts=scene.vertex_starts, sphere_centers=scene.sphere_centers,
        sphere_radii=scene.sphere_radii)


__all__ = ["CUBE_CORNERS", "ConvexScene", "box", "concatenate", "convex_hull", "empty_scene",
           "half_space", "polytope", "sphere", "without_redundant_planes",
           "without_the_lens_mount"]
