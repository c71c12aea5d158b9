"""The collision shapes of a pybullet client as convex solids, posed as the client has them.

Reads every body's links through the pybullet API (``getCollisionShapeData``,
``getMeshData``, ``getBasePositionAndOrientation``, ``getLinkStates``) and
gives a :class:`robot_sim.convex_scene.ConvexScene` in the world frame: the
floor plane as a half-space, boxes, spheres, convex meshes (pybullet's hull of
a URDF cylinder among them) as the hull of their vertices, implicit cylinders
as 64-sided prisms (within 0.12 % of the radius) and capsules as a prism plus
two balls. Shapes are what the physics collides with; the GL renderer draws
visual shapes instead (the same geometry for NAO and the World of Stairs).

The local geometry of each shape is built once and kept while the client's
bodies and shapes stay the same; each call then only reads link poses. A
shape the ray caster cannot draw (a height field, a concave triangle mesh
seen as its hull would be wrong) raises :class:`UnsupportedShapeError`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pybullet as pb

from robot_sim import convex_scene as cs

PLACEHOLDER_AABB = 0.005  # [m] AABB extent of a link without collision shape (2 mm seen)
CYLINDER_SIDES = 64  # sides of an implicit cylinder (pybullet hulls a URDF one with 32 x 2 points)


class UnsupportedShapeError(ValueError):
    """A collision shape the ray caster has no convex model for."""

    def __init__(self, body: int, link: int, geometry: int) -> None:
        self.body = body
        self.link = link
        self.geometry = geometry
        super().__init__(f"body {body} link {link}: pybullet geometry type {geometry} cannot be "
                         "ray cast (supported: plane, box, sphere, cylinder, capsule, convex "
                         "mesh); use the GL renderer (renderer = \"gl\")")


@dataclass(frozen=True)
class _LocalShapes:
    """All solids in their links' inertial frames, and which link slot owns each part."""

    scene: cs.ConvexScene
    plane_slot: np.ndarray  # (P,) link slot of each plane
    vertex_slot: np.ndarray  # (V,)
    sphere_slot: np.ndarray  # (S,)
    slots: tuple[tuple[int, int], ...]  # (body, link) of each slot


def _rotation(quat: tuple[float, ...]) -> np.ndarray:
    return np.array(pb.getMatrixFromQuaternion(quat), dtype=np.float64).reshape(3, 3)


def prism(radius: float, half_length: float, sides: int = CYLINDER_SIDES) -> cs.ConvexScene:
    """A regular prism along z inscribed in a cylinder (a cylinder for the ray caster)."""
    angles = 2.0 * math.pi * np.arange(sides) / sides
    ring = np.column_stack([np.cos(angles), np.sin(angles)]) * radius
    vertices = np.concatenate([np.column_stack([ring, np.full(sides, z)])
                               for z in (-half_length, half_length)])
    mid = angles + math.pi / sides  # side faces' normals point between two ring points
    side_normals = np.column_stack([np.cos(mid), np.sin(mid), np.zeros(sides)])
    normals = np.concatenate([side_normals, [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]])
    offsets = np.concatenate([np.full(sides, -radius * math.cos(math.pi / sides)),
                              [-half_length, -half_length]])
    return cs.polytope(normals, offsets, vertices)


class BulletShapes:
    """Reads the collision shapes of one pybullet client, for ray casting."""

    def __init__(self, client: int) -> None:
        """Remember the client; shapes are read on the first :meth:`world_scene`."""
        self.client = client
        self._key: object = None
        self._local: _LocalShapes | None = None

    def _shape_records(self) -> tuple[tuple[tuple[int, int, int, tuple[object, ...]], ...],
                                      tuple[tuple[int, int], ...]]:
        """(body, link, shape index, data) of every collision shape; links without any."""
        c = self.client
        records = []
        shapeless = []
        for i in range(pb.getNumBodies(physicsClientId=c)):
            body = pb.getBodyUniqueId(i, physicsClientId=c)
            for link in range(-1, pb.getNumJoints(body, physicsClientId=c)):
                shapes = pb.getCollisionShapeData(body, link, physicsClientId=c)
                if not shapes:
                    shapeless.append((body, link))
                for index, data in enumerate(shapes):
                    # data[0:2] (body, link) are not always filled in for compound shapes
                    records.append((body, link, index, tuple(data[2:])))
        return tuple(records), tuple(shapeless)

    def _check_shapeless(self, shapeless: tuple[tuple[int, int], ...]) -> None:
        """Refuse a link whose collision shape pybullet does not describe (a height field).

        A link without a collision shape has an AABB of a few mm at most (pybullet's
        placeholder); a larger one holds a shape the ray caster would not see.
        """
        for body, link in shapeless:
            low, high = pb.getAABB(body, link, physicsClientId=self.client)
            if max(h - lo for lo, h in zip(low, high, strict=True)) > PLACEHOLDER_AABB:
                raise UnsupportedShapeError(body, link, pb.GEOM_HEIGHTFIELD)

    def _local_solid(self, body: int, link: int, index: int, data: tuple[object, ...]
                     ) -> cs.ConvexScene:
        geometry, dims, _filename, pos, orn = data
        assert isinstance(dims, tuple) and isinstance(pos, tuple) and isinstance(orn, tuple)
        rotation = _rotation(orn)
        center = np.asarray(pos, dtype=np.float64)
        if geometry == pb.GEOM_BOX:
            return cs.box(np.asarray(dims) / 2.0, rotation, center)
        if geometry == pb.GEOM_SPHERE:
            return cs.sphere(center, float(dims[0]))
        if geometry == pb.GEOM_PLANE:
            normal = rotation @ np.asarray(dims, dtype=np.float64)
            return cs.half_space(normal, -float(normal @ center))
        if geometry in (pb.GEOM_CYLINDER, pb.GEOM_CAPSULE):
            length, radius = float(dims[0]), float(dims[1])
            solid = prism(radius, length / 2.0).transformed(rotation, center)
            if geometry == pb.GEOM_CAPSULE:
                ends = [cs.sphere(center + rotation[:, 2] * s * length / 2.0, radius)
                        for s in (-1.0, 1.0)]
                solid = cs.concatenate([solid, *ends])
            return solid
        if geometry == pb.GEOM_MESH:
            _, vertices = pb.getMeshData(body, link, collisionShapeIndex=index,
                                         physicsClientId=self.client)
            # getMeshData gives the points in the link's inertial frame (local frame applied)
            return cs.convex_hull(np.asarray(vertices, dtype=np.float64))
        raise UnsupportedShapeError(body, link, int(geometry))  # type: ignore[call-overload]

    def _build(self, records: tuple[tuple[int, int, int, tuple[object, ...]], ...]
               ) -> _LocalShapes:
        slots: dict[tuple[int, int], int] = {}
        solids: list[cs.ConvexScene] = []
        owners: list[int] = []
        for body, link, index, data in records:
            slot = slots.setdefault((body, link), len(slots))
            solids.append(self._local_solid(body, link, index, data))
            owners.append(slot)

        def repeat(counts: list[int]) -> np.ndarray:
            return np.repeat(np.asarray(owners, dtype=np.int64), counts)

        scene = cs.concatenate(solids)
        return _LocalShapes(
            scene=scene,
            plane_slot=repeat([len(s.plane_offsets) for s in solids]),
            vertex_slot=repeat([len(s.vertices) for s in solids]),
            sphere_slot=repeat([len(s.sphere_radii) for s in solids]),
            slots=tuple(slots))

    def _slot_poses(self, slots: tuple[tuple[int, int], ...]
                    ) -> tuple[np.ndarray, np.ndarray]:
        """World rotation (L, 3, 3) and position (L, 3) of each slot's inertial frame."""
        c = self.client
        rotations = np.empty((len(slots), 3, 3))
        positions = np.empty((len(slots), 3))
        by_body: dict[int, list[tuple[int, int]]] = {}
        for slot, (body, link) in enumerate(slots):
            by_body.setdefault(body, []).append((slot, link))
        for body, entries in by_body.items():
            links = [link for _, link in entries if link >= 0]
            states = (pb.getLinkStates(body, links, computeForwardKinematics=1,
                                       physicsClientId=c) if links else [])
            state_of = dict(zip(links, states, strict=True))
            for slot, link in entries:
                if link < 0:
                    pos, orn = pb.getBasePositionAndOrientation(body, physicsClientId=c)
                else:
                    pos, orn = state_of[link][0], state_of[link][1]  # inertial frame
                rotations[slot] = _rotation(orn)
                positions[slot] = pos
        return rotations, positions

    def world_scene(self) -> cs.ConvexScene:
        """Every collision shape of the client where it is now, in the world frame."""
        records, shapeless = self._shape_records()
        if (records, shapeless) != self._key or self._local is None:
            self._check_shapeless(shapeless)
            self._local = self._build(records)
            self._key = (records, shapeless)
        local = self._local
        rot, pos = self._slot_poses(local.slots)
        s = local.scene
        normals = np.einsum("pij,pj->pi", rot[local.plane_slot], s.plane_normals)
        return cs.ConvexScene(
            plane_normals=normals,
            plane_offsets=s.plane_offsets - np.einsum("pi,pi->p", normals,
                                                      pos[local.plane_slot]),
            plane_starts=s.plane_starts,
            vertices=np.einsum("vij,vj->vi", rot[local.vertex_slot], s.vertices)
            + pos[local.vertex_slot],
            vertex_starts=s.vertex_starts,
            sphere_centers=np.einsum("sij,sj->si", rot[local.sphere_slot], s.sphere_centers)
            + pos[local.sphere_slot],
            sphere_radii=s.sphere_radii)
