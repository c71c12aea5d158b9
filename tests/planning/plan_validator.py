"""Independent plan validator: re-derives R1-R3 from the map with its own simple code.

It shares nothing with runtime.planning but the swing-path function (the one
the gait executes, which the plan must follow). Cells are tested by their
centres against the exact sole rectangle (no growth), cell by cell.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from protocol.mapfile import GridMap
from runtime.swing import swing_path

EPS = 1e-6  # [m] float32 map round-off


@dataclass
class Limits:
    """What the validator enforces (thesis values unless a test says otherwise)."""

    length: float = 0.15
    width: float = 0.075
    dz_max: float = 0.045
    tolerance: float = 0.0  # R2
    swing_tolerance: float = 0.0  # R3
    h_min: float = 0.02
    h_max: float = 0.07
    catalogue: tuple[tuple[float, float, float], ...] | None = None  # left w.r.t. right


def cells_under(grid: GridMap, x: float, y: float, yaw: float, length: float,
                width: float) -> list[tuple[int, int, float]]:
    """(iy, ix, height) of every cell whose centre lies inside the rectangle; NaN off-map."""
    res = grid.resolution
    ox, oy = grid.origin
    ny, nx = grid.elevation.shape
    c, s = math.cos(yaw), math.sin(yaw)
    r = math.hypot(length, width) / 2 + res
    out = []
    for iy in range(math.floor((y - r - oy) / res), math.floor((y + r - oy) / res) + 1):
        for ix in range(math.floor((x - r - ox) / res), math.floor((x + r - ox) / res) + 1):
            cx = ox + (ix + 0.5) * res - x
            cy = oy + (iy + 0.5) * res - y
            u, v = c * cx + s * cy, -s * cx + c * cy
            if abs(u) <= length / 2 and abs(v) <= width / 2:
                inside = 0 <= iy < ny and 0 <= ix < nx
                out.append((iy, ix, float(grid.elevation[iy, ix]) if inside else math.nan))
    return out


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def violations(doc: dict, grid: GridMap, limits: Limits,
               goal: tuple[float, float, float] | None = None) -> list[str]:
    """Every way the DESIGN 4.3 plan ``doc`` breaks R1-R3 (or the goal); [] when valid."""
    problems: list[str] = []
    feet = {side: dict(doc["start"][side]) for side in ("left", "right")}
    last_side = None
    for j, step in enumerate(doc["footsteps"]):
        side = step["side"]
        other = "right" if side == "left" else "left"
        if side == last_side:
            problems.append(f"step {j}: {side} moves twice in a row")
        last_side = side
        support, before = feet[other], feet[side]
        # catalogue: pose of the new foot in the support frame
        if limits.catalogue is not None:
            c, s = math.cos(support["yaw"]), math.sin(support["yaw"])
            dx, dy = step["x"] - support["x"], step["y"] - support["y"]
            rel = (c * dx + s * dy, -s * dx + c * dy, _wrap(step["yaw"] - support["yaw"]))
            if side == "right":
                rel = (rel[0], -rel[1], -rel[2])
            if not any(abs(rel[0] - p[0]) < 1e-6 and abs(rel[1] - p[1]) < 1e-6
                       and abs(_wrap(rel[2] - p[2])) < 1e-6 for p in limits.catalogue):
                problems.append(f"step {j}: {rel} is not in the catalogue")
        # R2: every cell under the sole known and at the footstep's height
        for iy, ix, h in cells_under(grid, step["x"], step["y"], step["yaw"], limits.length,
                                     limits.width):
            if math.isnan(h):
                problems.append(f"step {j}: unknown cell ({iy}, {ix}) under the sole")
                break
            if abs(h - step["z"]) > limits.tolerance + EPS:
                problems.append(f"step {j}: cell ({iy}, {ix}) at {h:.4f} m under a sole at "
                                f"{step['z']:.4f} m (R2)")
                break
        # R1
        if abs(step["z"] - support["z"]) > limits.dz_max + EPS:
            problems.append(f"step {j}: height step {step['z'] - support['z']:.4f} m (R1)")
        # R3: the swing is the shared path, and the sole box clears the terrain
        h = step["swing_height"]
        if not limits.h_min - EPS <= h <= limits.h_max + EPS:
            problems.append(f"step {j}: apex {h} outside [h_min, h_max]")
        samples = np.asarray(step["swing"], dtype=float)
        start = np.array([before["x"], before["y"], before["z"], before["yaw"]])
        end = np.array([step["x"], step["y"], step["z"], step["yaw"]])
        expected = swing_path(start, end, h, np.linspace(0.0, 1.0, len(samples)))
        if samples.shape[1] != 3 or np.abs(samples - expected[:, :3]).max() > 1e-9:
            problems.append(f"step {j}: swing samples are not runtime.swing.swing_path")
        for k in range(1, len(samples) - 1):
            x, y, z, yaw = expected[k]
            hit = [(iy, ix, hh) for iy, ix, hh in cells_under(grid, x, y, yaw, limits.length,
                                                               limits.width)
                   if math.isnan(hh) or hh > z + limits.swing_tolerance + EPS]
            if hit:
                problems.append(f"step {j}: swing sample {k} at z {z:.4f} m hits cell "
                                f"{hit[0]} (R3)")
                break
        feet[side] = {"x": step["x"], "y": step["y"], "z": step["z"], "yaw": step["yaw"]}
    if goal is not None:
        mx = 0.5 * (feet["left"]["x"] + feet["right"]["x"])
        my = 0.5 * (feet["left"]["y"] + feet["right"]["y"])
        if math.hypot(mx - goal[0], my - goal[1]) > goal[2] + 1e-9:
            problems.append(f"final midpoint ({mx:.3f}, {my:.3f}) is not in the goal region")
    return problems
