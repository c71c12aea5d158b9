"""The robot's own feet and shins out of its depth points (elevation_mapping's robot self-filter).

NAO's head camera looks down past its own legs: the feet and shins come back as
points 3-30 cm above the floor right where the robot stands, and fused into the
map they make a bump under every stance (a planned step from there then breaks
R2 or R3). Each foot is a box around its sole (a little larger than the sole, as
the estimate is a little off): a point inside the box in x and y and above the
sole's bottom is the robot, not the terrain, and is dropped before fusion.

Pure: numpy in, numpy out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from runtime.jit import njit
from runtime.mapping.projection import MeasuredPoints


@dataclass(frozen=True)
class FootBox:
    """Where one foot (and the leg above it) is.

    Attributes:
        x: Sole centre x [m], world.
        y: Sole centre y [m], world.
        z: Sole bottom height [m], world.
        yaw: Sole heading [rad].
        half_length: Half the box along the sole [m].
        half_width: Half the box across the sole [m].
    """

    x: float
    y: float
    z: float
    yaw: float
    half_length: float = 0.11
    half_width: float = 0.07

    def inside(self, xyz: np.ndarray, clearance: float) -> np.ndarray:
        """Which points (N, 3) are in the box and above the sole by ``clearance`` [m]."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        dx = xyz[:, 0] - self.x
        dy = xyz[:, 1] - self.y
        along = c * dx + s * dy
        across = -s * dx + c * dy
        return ((np.abs(along) <= self.half_length) & (np.abs(across) <= self.half_width)
                & (xyz[:, 2] > self.z + clearance))


@njit
def _drop_kernel(xyz: np.ndarray, variance: np.ndarray, boxes: np.ndarray,
                 clearance: float) -> int:
    """Compact the points not in any box to the front of ``xyz``/``variance``; their count.

    ``boxes`` rows: (x, y, z, cos yaw, sin yaw, half length, half width).
    """
    kept = 0
    for i in range(xyz.shape[0]):
        px, py, pz = xyz[i, 0], xyz[i, 1], xyz[i, 2]
        robot = False
        for b in range(boxes.shape[0]):
            dx = px - boxes[b, 0]
            dy = py - boxes[b, 1]
            along = boxes[b, 3] * dx + boxes[b, 4] * dy
            across = -boxes[b, 4] * dx + boxes[b, 3] * dy
            if (abs(along) <= boxes[b, 5] and abs(across) <= boxes[b, 6]
                    and pz > boxes[b, 2] + clearance):
                robot = True
                break
        if not robot:
            if kept != i:
                xyz[kept, 0] = px
                xyz[kept, 1] = py
                xyz[kept, 2] = pz
                variance[kept] = variance[i]
            kept += 1
    return kept


def without_robot(points: MeasuredPoints, feet: list[FootBox],
                  clearance: float = 0.008) -> tuple[MeasuredPoints, int]:
    """``points`` less those on the robot's feet and legs; and how many were dropped.

    A point less than ``clearance`` [m] above a sole's bottom is kept: it is the
    floor beside the foot (or the floor the foot stands on, seen past its edge).
    The points are compacted in place (the arrays of ``points`` are reused, as the
    mapper's projection buffers are): the result views into them.
    """
    if not feet or len(points) == 0:
        return points, 0
    xyz = np.ascontiguousarray(points.xyz, dtype=np.float64)
    variance = np.ascontiguousarray(points.variance, dtype=np.float64)
    boxes = np.array([[f.x, f.y, f.z, math.cos(f.yaw), math.sin(f.yaw), f.half_length,
                       f.half_width] for f in feet], dtype=np.float64)
    kept = _drop_kernel(xyz, variance, boxes, float(clearance))
    return MeasuredPoints(xyz[:kept], variance[:kept]), int(xyz.shape[0] - kept)


__all__ = ["FootBox", "without_robot"]
