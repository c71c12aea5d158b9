"""Scenario file (DESIGN 4.2): a World of Stairs, a start stance, a goal.

The scenario is a contract like the wire format: the simulator builds its
world from it, the planner tests rasterise its ground truth, and other
programs write scenario files against the same schema. Loading validates
everything and raises ScenarioError naming the field.

Terrain: every ``[[patch]]`` is a box from the floor (z = 0) up to its
``height``, whose top is a horizontal patch. Boxes may overlap: the terrain is
their union, each point as high as the highest top covering it, exactly as
the simulator builds it (one static box per patch, robot_sim.world), so a box
may stand on a step (written whole, overlapping the tread under it) and boxes
may share an edge. The rasteriser samples that union at cell centres.
"""

from __future__ import annotations

import math
import os
import tomllib
from dataclasses import dataclass
from typing import Any

import numpy as np

from protocol.checks import finite_number, in_range, one_of
from protocol.errors import ScenarioError
from protocol.mapfile import GridMap

MAP_SOURCES = ("ground-truth", "depth")
SIDES = ("left", "right")
FLOOR_HEIGHT = 0.0  # [m] the floor is z = 0 (DESIGN 4.2)


@dataclass(frozen=True)
class Patch:
    """A box from the floor up, whose top surface is a horizontal patch.

    Patches may overlap: where they do, the highest top is the terrain.

    Attributes:
        center: (x, y) [m] of the box centre.
        size: (x, y) extent [m] in the box frame.
        height: Top surface above the floor [m].
        yaw: Box orientation about z [rad].
    """

    center: tuple[float, float]
    size: tuple[float, float]
    height: float
    yaw: float = 0.0

    def corners(self) -> np.ndarray:
        """The four (x, y) corners [m], counter-clockwise, shape (4, 2)."""
        hx, hy = self.size[0] / 2.0, self.size[1] / 2.0
        local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        rot = np.array([[c, -s], [s, c]])
        return local @ rot.T + np.asarray(self.center)

    def contains(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Whether world points lie on the patch (half-open on the far edges)."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        dx, dy = x - self.center[0], y - self.center[1]
        u, v = c * dx + s * dy, -s * dx + c * dy
        hx, hy = self.size[0] / 2.0, self.size[1] / 2.0
        return (u >= -hx) & (u < hx) & (v >= -hy) & (v < hy)


@dataclass(frozen=True)
class ScenarioFootstep:
    """A hand-written footstep (thesis Ch. 5.2-5.3), in execution order."""

    side: str
    x: float
    y: float
    z: float
    yaw: float = 0.0


@dataclass(frozen=True)
class Scenario:
    """A parsed, validated scenario file."""

    name: str
    description: str
    start: tuple[float, float, float]  # x [m], y [m], yaw [rad] of the feet midpoint
    goal_position: tuple[float, float]  # [m]
    goal_radius: float  # [m]
    map_source: str
    map_resolution: float  # [m]
    patches: tuple[Patch, ...]
    footsteps: tuple[ScenarioFootstep, ...]
    path: str = ""

    def ground_height(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
        """Ground-truth terrain height [m] at world points: the union of the boxes.

        The highest top of the patches containing a point, else the floor.
        """
        xa = np.asarray(x, dtype=np.float64)
        ya = np.asarray(y, dtype=np.float64)
        xa, ya = np.broadcast_arrays(xa, ya)
        height = np.full(xa.shape, FLOOR_HEIGHT)
        for patch in self.patches:
            inside = patch.contains(xa, ya)
            height = np.where(inside, np.maximum(height, patch.height), height)
        return height

    def start_midpoint(self) -> tuple[float, float, float, float]:
        """Where the robot starts: sole midpoint (x, y, z, yaw), z the ground below it."""
        x, y, yaw = self.start
        return (x, y, float(self.ground_height(x, y)), yaw)

    def bounds(self, margin: float = 0.5) -> tuple[float, float, float, float]:
        """World box (x_min, x_max, y_min, y_max) [m] around start, goal and patches."""
        points = [np.array(self.start[:2]), np.array(self.goal_position)]
        points += [p.corners() for p in self.patches]
        allpts = np.vstack([np.atleast_2d(p) for p in points])
        x_min, y_min = allpts.min(axis=0) - margin
        x_max, y_max = allpts.max(axis=0) + margin
        return float(x_min), float(x_max), float(y_min), float(y_max)

    def rasterise(self, resolution: float | None = None, margin: float = 0.5) -> GridMap:
        """Ground-truth DESIGN 4.1 map: each cell the highest top covering its centre."""
        res = float(resolution if resolution is not None else self.map_resolution)
        if not math.isfinite(res) or res <= 0.0:
            raise ScenarioError(f"must be positive, got {res}", field="map.resolution")
        x_min, x_max, y_min, y_max = self.bounds(margin)
        ox = math.floor(x_min / res) * res
        oy = math.floor(y_min / res) * res
        nx = math.ceil((x_max - ox) / res)
        ny = math.ceil((y_max - oy) / res)
        xs = ox + (np.arange(nx) + 0.5) * res
        ys = oy + (np.arange(ny) + 0.5) * res
        gx, gy = np.meshgrid(xs, ys)
        elevation = self.ground_height(gx, gy).astype(np.float32)
        return GridMap(elevation=elevation, resolution=res, origin=np.array([ox, oy]),
                       frame="world")


_TOP_KEYS = {"name", "description", "robot", "goal", "map", "patch", "footstep"}
_SECTION_KEYS = {
    "robot": ({"start"}, set()),
    "goal": ({"position"}, {"radius"}),
    "map": ({"source"}, {"resolution"}),
    "patch": ({"center", "size", "height"}, {"yaw"}),
    "footstep": ({"side", "x", "y", "z"}, {"yaw"}),
}


def _number(value: Any, field: str) -> float:
    return finite_number(value, field, error=ScenarioError)


def _vector(value: Any, n: int, field: str) -> tuple[float, ...]:
    if not isinstance(value, list) or len(value) != n:
        raise ScenarioError(f"must be a list of {n} numbers", field=field)
    return tuple(_number(v, f"{field}[{i}]") for i, v in enumerate(value))


def _check_keys(table: Any, section: str, field: str) -> dict[str, Any]:
    if not isinstance(table, dict):
        raise ScenarioError("must be a table", field=field)
    required, optional = _SECTION_KEYS[section]
    for key in required:
        if key not in table:
            raise ScenarioError("missing", field=f"{field}.{key}")
    for key in table:
        if key not in required | optional:
            raise ScenarioError("unknown field", field=f"{field}.{key}")
    return table


def parse_scenario(data: dict[str, Any], path: str = "") -> Scenario:
    """Validate a decoded scenario TOML document."""
    try:
        for key in data:
            if key not in _TOP_KEYS:
                raise ScenarioError("unknown field", field=key)
        for key in ("name", "robot", "goal", "map"):
            if key not in data:
                raise ScenarioError("missing", field=key)
        name = data["name"]
        if not isinstance(name, str) or not name:
            raise ScenarioError("must be a non-empty string", field="name")
        description = data.get("description", "")
        if not isinstance(description, str):
            raise ScenarioError("must be a string", field="description")

        robot = _check_keys(data["robot"], "robot", "robot")
        start = _vector(robot["start"], 3, "robot.start")

        goal = _check_keys(data["goal"], "goal", "goal")
        goal_position = _vector(goal["position"], 2, "goal.position")
        goal_radius = _number(goal.get("radius", 0.10), "goal.radius")
        in_range(goal_radius, "goal.radius", gt=0.0, unit="m", error=ScenarioError)

        map_table = _check_keys(data["map"], "map", "map")
        source = map_table["source"]
        one_of(source, MAP_SOURCES, "map.source", error=ScenarioError)
        resolution = _number(map_table.get("resolution", 0.01), "map.resolution")
        in_range(resolution, "map.resolution", ge=0.001, le=1.0, unit="m", error=ScenarioError)

        patches_raw = data.get("patch", [])
        if not isinstance(patches_raw, list):
            raise ScenarioError("must be an array of tables ([[patch]])", field="patch")
        patches = []
        for i, raw in enumerate(patches_raw):
            field = f"patch[{i}]"
            table = _check_keys(raw, "patch", field)
            center = _vector(table["center"], 2, f"{field}.center")
            size = _vector(table["size"], 2, f"{field}.size")
            if min(size) <= 0.0:
                raise ScenarioError(f"must be positive, got {list(size)}", field=f"{field}.size")
            height = _number(table["height"], f"{field}.height")  # above the floor
            in_range(height, f"{field}.height", gt=0.0, unit="m", error=ScenarioError)
            yaw = _number(table.get("yaw", 0.0), f"{field}.yaw")
            # overlapping patches are fine: the terrain is their union (module docstring)
            patches.append(Patch((center[0], center[1]), (size[0], size[1]), height, yaw))

        steps_raw = data.get("footstep", [])
        if not isinstance(steps_raw, list):
            raise ScenarioError("must be an array of tables ([[footstep]])", field="footstep")
        footsteps = []
        for i, raw in enumerate(steps_raw):
            field = f"footstep[{i}]"
            table = _check_keys(raw, "footstep", field)
            side = table["side"]
            one_of(side, SIDES, f"{field}.side", error=ScenarioError)
            footsteps.append(ScenarioFootstep(
                side=side,
                x=_number(table["x"], f"{field}.x"),
                y=_number(table["y"], f"{field}.y"),
                z=_number(table["z"], f"{field}.z"),
                yaw=_number(table.get("yaw", 0.0), f"{field}.yaw"),
            ))
    except ScenarioError as exc:
        if path and not exc.source:
            raise ScenarioError(exc.detail, field=exc.field, source=path) from None
        raise
    return Scenario(name=name, description=description,
                    start=(start[0], start[1], start[2]),
                    goal_position=(goal_position[0], goal_position[1]),
                    goal_radius=goal_radius, map_source=source, map_resolution=resolution,
                    patches=tuple(patches), footsteps=tuple(footsteps), path=path)


def load_scenario(path: str | os.PathLike[str]) -> Scenario:
    """Read and validate a scenario TOML file (DESIGN 4.2)."""
    source = os.fspath(path)
    try:
        with open(source, "rb") as handle:
            data = tomllib.load(handle)
    except FileNotFoundError:
        raise ScenarioError("no such file", source=source) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"cannot read ({exc})", source=source) from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"not valid TOML ({exc})", source=source) from None
    return parse_scenario(data, source)
