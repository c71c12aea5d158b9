"""The safe zone (thesis Ch. 2.3): fill the cells the head camera cannot see under the feet.

The camera on NAO's head never sees the ground under and just around the
robot, so before planning the map gets a patch there at the feet's height:
the cells under each sole always take that foot's height (the foot stands
there); the other cells of a rectangle around the feet midpoint take the
height of the nearer foot where they are unknown (or everywhere with
``overwrite_known``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from protocol.errors import InputError
from protocol.mapfile import GridMap
from runtime.mapping.config import SafeZoneConfig

SAFE_ZONE_VARIANCE = 9.0e-6  # [m^2] variance given to filled cells (elevation_mapping's minimum)


def _foot(pose: Sequence[float], name: str) -> tuple[float, float, float, float]:
    values = [float(v) for v in pose]
    if len(values) != 4 or not all(math.isfinite(v) for v in values):
        raise InputError(f"must be four finite numbers (x, y, z, yaw), got {pose!r}", field=name)
    return values[0], values[1], values[2], values[3]


def safe_zone_mask(grid: GridMap, left: Sequence[float], right: Sequence[float],
                   config: SafeZoneConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Masks (sole cells, zone cells) and the fill height per cell [m]."""
    feet = (_foot(left, "left_foot"), _foot(right, "right_foot"))
    xs, ys = grid.cell_centers()
    gx, gy = np.meshgrid(xs, ys)
    soles = np.zeros(gx.shape, dtype=bool)
    distance = []
    for fx, fy, _, fyaw in feet:
        c, s = math.cos(fyaw), math.sin(fyaw)
        u = c * (gx - fx) + s * (gy - fy)
        v = -s * (gx - fx) + c * (gy - fy)
        soles |= (np.abs(u) <= config.sole_length / 2) & (np.abs(v) <= config.sole_width / 2)
        distance.append(np.hypot(gx - fx, gy - fy))
    height = np.where(distance[0] <= distance[1], feet[0][2], feet[1][2])
    mx, my = (feet[0][0] + feet[1][0]) / 2, (feet[0][1] + feet[1][1]) / 2
    yaw = math.atan2(math.sin(feet[0][3]) + math.sin(feet[1][3]),
                     math.cos(feet[0][3]) + math.cos(feet[1][3]))
    c, s = math.cos(yaw), math.sin(yaw)
    u = c * (gx - mx) + s * (gy - my)
    v = -s * (gx - mx) + c * (gy - my)
    zone = (u >= -config.behind) & (u <= config.ahead) & (np.abs(v) <= config.side)
    return soles, zone | soles, height


def apply_safe_zone(grid: GridMap, left: Sequence[float], right: Sequence[float],
                    config: SafeZoneConfig) -> GridMap:
    """A copy of ``grid`` with the safe zone filled (feet poses: sole centre x, y, z, yaw)."""
    if not config.enabled:
        return grid
    soles, zone, height = safe_zone_mask(grid, left, right, config)
    unknown = ~np.isfinite(grid.elevation)
    fill = soles | (zone & (unknown | config.overwrite_known))
    elevation = np.where(fill, height, grid.elevation).astype(np.float32)

    def layer(values: np.ndarray | None, fill_value: np.ndarray | float) -> np.ndarray | None:
        if values is None:
            return None
        return np.where(fill, fill_value, values).astype(np.float32)

    return GridMap(elevation=elevation, resolution=grid.resolution, origin=grid.origin.copy(),
                   variance=layer(grid.variance, SAFE_ZONE_VARIANCE),
                   min=layer(grid.min, height), max=layer(grid.max, height), frame=grid.frame)
