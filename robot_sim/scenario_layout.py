"""One geometric draw of a generated World of Stairs, as a DESIGN 4.2 document.

Every geometry is laid out in a *travel frame*: u from the start towards the
goal, v to its left; the robot starts at the world origin. A draw
(:func:`draw_layout`) picks the travel direction, the goal's bearing and
distance, and the family's patches (stairs up, up and down, platforms, boxes
on steps) from the generator; a draw that breaks a geometric rule comes back
as None and the caller draws again. Whether the goal is reachable is
:mod:`robot_sim.scenario_gen`'s question, not this module's.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from runtime.angles import wrap_angle

BEARINGS = ("ahead", "beside", "behind")

RISER_RANGE = (0.01, 0.04)  # [m] height of one riser (issue 9: 1-4 cm)
TREAD_RANGE = (0.20, 0.60)  # [m] depth of one tread (issue 9: 20-60 cm)
GOAL_DISTANCE_RANGE = (1.0, 2.0)  # [m] start midpoint to goal centre
GOAL_RADIUS = 0.10  # [m] the thesis' goal circle (Ch. 5.4-5.5)
BEARING_JITTER = math.radians(20.0)  # [rad] around 0, +-90 and 180 deg
# [m] floor-only disc around the start midpoint: the soles' corners are within 0.12 m of
# it in any stance of the start (a turn in place sweeps that circle), plus 13 cm to a riser
START_CLEARANCE = 0.25
# [m] the goal circle plus the stance's half diagonal (soles 15 x 7.5 cm, 11 cm apart:
# 0.123 m): a disc this large on one level holds the robot anywhere in the goal circle
GOAL_STAND_RADIUS = GOAL_RADIUS + 0.125
OBSTACLE_EXTRA = (0.015, 0.105)  # [m] obstacles are dz_max + 1.5 cm .. dz_max + 10.5 cm tall
PLATFORM_SIZE = ((0.20, 0.60), (0.20, 0.80))  # [m] platform extent along u, v
BOX_DEPTH_MIN = 0.10  # [m] a box on a tread is at least this deep (along u)
BOX_WIDTH = (0.15, 0.50)  # [m] and this wide (along v)
GAP = 0.02  # [m] least distance between two platforms
ROUND_M = 4  # decimals [m] of the drawn dimensions (0.1 mm): readable files


@dataclass(frozen=True)
class _Frame:
    """Travel frame: origin at the start midpoint, u along ``theta`` [rad], v to its left."""

    theta: float

    def point(self, u: float, v: float) -> tuple[float, float]:
        c, s = math.cos(self.theta), math.sin(self.theta)
        return (c * u - s * v, s * u + c * v)

    def box(self, u0: float, u1: float, v0: float, v1: float, height: float,
            yaw: float = 0.0) -> dict[str, Any]:
        """A patch over [u0, u1] x [v0, v1] of the frame (rotated by ``yaw`` about its centre)."""
        cx, cy = self.point(0.5 * (u0 + u1), 0.5 * (v0 + v1))
        # 0.1 nm: readable files; neighbours stay within the contract's 1 nm of touching
        return {"center": [round(cx, 10), round(cy, 10)],
                "size": [round(u1 - u0, 10), round(v1 - v0, 10)], "height": height,
                "yaw": wrap_angle(self.theta + yaw)}


def _rect_distance(u0: float, u1: float, v0: float, v1: float, u: float, v: float) -> float:
    """Distance [m] from (u, v) to the axis-aligned rectangle (0 inside)."""
    du = max(u0 - u, 0.0, u - u1)
    dv = max(v0 - v, 0.0, v - v1)
    return math.hypot(du, dv)


def _rotated_rect_distance(cu: float, cv: float, hu: float, hv: float, yaw: float,
                           u: float, v: float) -> float:
    """Distance [m] from (u, v) to a rectangle of half extents (hu, hv) rotated by ``yaw``."""
    c, s = math.cos(yaw), math.sin(yaw)
    du, dv = u - cu, v - cv
    lu, lv = c * du + s * dv, -s * du + c * dv
    return _rect_distance(-hu, hu, -hv, hv, lu, lv)


def _r(value: float) -> float:
    return round(float(value), ROUND_M)


@dataclass
class _Level:
    """One tread of a stair in the travel frame: u in [u0, u1], at ``height`` [m]."""

    u0: float
    u1: float
    height: float


@dataclass
class _Stairs:
    levels: list[_Level]  # treads in order along u (floor between them is omitted)
    v0: float
    v1: float
    risers: list[float]  # [m] signed (+ up, - down), in order
    treads: list[float]  # [m] the depths of the treads between two risers


def _uniform(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    return _r(rng.uniform(*bounds))


def _stairs_up(rng: np.random.Generator, distance: float, width: tuple[float, float],
               ) -> _Stairs | None:
    """Floor, 1-5 risers up, the goal on the top landing at u = distance."""
    first = _uniform(rng, (START_CLEARANCE + 0.05, 0.60))
    room = distance - GOAL_STAND_RADIUS - first  # [m] for the treads below the top
    if room < 0.0:
        return None
    n_mid = int(rng.integers(0, min(4, math.floor(room / TREAD_RANGE[0])) + 1))
    treads = [_uniform(rng, TREAD_RANGE) for _ in range(n_mid)]
    if sum(treads) > room:
        return None
    risers = [_uniform(rng, RISER_RANGE) for _ in range(n_mid + 1)]
    end = _r(distance + GOAL_STAND_RADIUS + rng.uniform(0.0, 0.5))
    edges = [first]
    for t in treads:
        edges.append(_r(edges[-1] + t))
    edges.append(end)
    heights = [_r(sum(risers[:i + 1])) for i in range(len(risers))]
    levels = [_Level(edges[i], edges[i + 1], heights[i]) for i in range(len(heights))]
    v0, v1 = _lateral(rng, width)
    return _Stairs(levels, v0, v1, risers, treads)


def _partition(rng: np.random.Generator, total: float, count: int) -> list[float] | None:
    """``count`` risers [m] within RISER_RANGE summing exactly to ``total`` (None: redraw)."""
    parts = [_r(p) for p in total * rng.dirichlet(np.ones(count))]
    parts[-1] = _r(total - sum(parts[:-1]))
    lo, hi = RISER_RANGE
    if any(not lo - 1e-9 <= p <= hi + 1e-9 for p in parts):
        return None
    return parts


def _stairs_up_down(rng: np.random.Generator, distance: float, width: tuple[float, float],
                    ) -> _Stairs | None:
    """Floor, 1-3 risers up, a top tread, risers down to the floor, the goal on the floor."""
    first = _uniform(rng, (START_CLEARANCE + 0.05, 0.50))
    k_up = int(rng.integers(1, 4))
    up = [_uniform(rng, RISER_RANGE) for _ in range(k_up)]
    top = _r(sum(up))
    k_min = math.ceil(top / RISER_RANGE[1] - 1e-9)
    k_max = min(4, math.floor(top / RISER_RANGE[0] + 1e-9))
    if k_max < k_min:
        return None
    k_down = int(rng.integers(k_min, k_max + 1))
    down = _partition(rng, top, k_down)
    if down is None:
        return None
    # treads: k_up - 1 on the way up, the top one, k_down - 1 on the way down
    treads = [_uniform(rng, TREAD_RANGE) for _ in range(k_up + k_down - 1)]
    if first + sum(treads) > distance - GOAL_STAND_RADIUS:
        return None
    heights = [_r(sum(up[:i + 1])) for i in range(k_up)]
    heights += [_r(top - sum(down[:i + 1])) for i in range(k_down - 1)]
    edges = [first]
    for t in treads:
        edges.append(_r(edges[-1] + t))
    levels = [_Level(edges[i], edges[i + 1], heights[i]) for i in range(len(heights))]
    v0, v1 = _lateral(rng, width)
    return _Stairs(levels, v0, v1, [*up, *(-d for d in down)], treads)


def _lateral(rng: np.random.Generator, width: tuple[float, float]) -> tuple[float, float]:
    """The stair's v range: ``width`` wide, the goal line (v = 0) well inside it."""
    w = _uniform(rng, width)
    slack = max(0.0, w / 2.0 - GOAL_STAND_RADIUS - 0.05)
    centre = _r(rng.uniform(-min(slack, 0.3), min(slack, 0.3)))
    return _r(centre - w / 2.0), _r(centre + w / 2.0)


@dataclass
class _Box:
    """A box standing on tread ``level`` of a stair: [u0, u1] x [v0, v1], ``rise`` above it."""

    level: int
    u0: float
    u1: float
    v0: float
    v1: float
    rise: float  # [m] top above the tread


def _boxes_on_steps(rng: np.random.Generator, stairs: _Stairs, distance: float,
                    dz_max: float) -> list[_Box] | None:
    """1-2 boxes on distinct treads, clear of the start and of the goal's standing disc."""
    count = int(rng.integers(1, 3))
    if count > len(stairs.levels):
        return None
    chosen = rng.choice(len(stairs.levels), size=count, replace=False)
    boxes = []
    for index in sorted(int(i) for i in chosen):
        level = stairs.levels[index]
        if level.u1 - level.u0 < BOX_DEPTH_MIN:
            return None
        u0 = _r(rng.uniform(level.u0, level.u1 - BOX_DEPTH_MIN))
        u1 = _r(min(level.u1, u0 + rng.uniform(BOX_DEPTH_MIN, 0.5)))
        w = _uniform(rng, BOX_WIDTH)
        vc = _r(rng.uniform(-0.35, 0.35))  # near the straight line, where it is in the way
        v0, v1 = _r(vc - w / 2.0), _r(vc + w / 2.0)
        if v0 < stairs.v0 or v1 > stairs.v1:
            return None
        tall = bool(rng.integers(0, 2))
        rise = (_r(dz_max + rng.uniform(*OBSTACLE_EXTRA)) if tall
                else _uniform(rng, RISER_RANGE))
        if (_rect_distance(u0, u1, v0, v1, distance, 0.0) < GOAL_STAND_RADIUS
                or _rect_distance(u0, u1, v0, v1, 0.0, 0.0) < START_CLEARANCE):
            return None
        boxes.append(_Box(index, u0, u1, v0, v1, rise))
    return boxes


def _stair_patches(frame: _Frame, stairs: _Stairs, boxes: list[_Box],
                   tiled: bool) -> list[dict[str, Any]]:
    """Treads as boxes from the floor up; boxes on top (overlapping, or the tread tiled round)."""
    on_level = {box.level: box for box in boxes}
    patches = []
    for i, level in enumerate(stairs.levels):
        box = on_level.get(i)
        if box is None or not tiled:
            patches.append(frame.box(level.u0, level.u1, stairs.v0, stairs.v1, level.height))
            continue
        pieces = [(level.u0, box.u0, stairs.v0, stairs.v1), (box.u1, level.u1, stairs.v0,
                                                               stairs.v1),
                  (box.u0, box.u1, stairs.v0, box.v0), (box.u0, box.u1, box.v1, stairs.v1)]
        for u0, u1, v0, v1 in pieces:
            if u1 - u0 > 1e-6 and v1 - v0 > 1e-6:
                patches.append(frame.box(u0, u1, v0, v1, level.height))
    for box in boxes:
        top = _r(stairs.levels[box.level].height + box.rise)
        patches.append(frame.box(box.u0, box.u1, box.v0, box.v1, top))
    return patches


def _platforms(rng: np.random.Generator, frame: _Frame, distance: float,
               dz_max: float) -> tuple[list[dict[str, Any]], dict[str, Any]] | None:
    """1-4 platforms taller than dz_max; the first one across the straight line to the goal."""
    count = int(rng.integers(1, 5))
    placed: list[tuple[float, float, float]] = []  # (u, v, circumradius) [m]
    patches = []
    heights = []
    for i in range(count):
        hu, hv = _uniform(rng, PLATFORM_SIZE[0]) / 2.0, _uniform(rng, PLATFORM_SIZE[1]) / 2.0
        yaw = _r(rng.uniform(-math.pi / 2.0, math.pi / 2.0))
        if i == 0:
            cu, cv = _r(distance * rng.uniform(0.35, 0.65)), _r(rng.uniform(-0.05, 0.05))
        else:
            cu, cv = _r(rng.uniform(-0.3, distance + 0.3)), _r(rng.uniform(-0.8, 0.8))
        height = _r(dz_max + rng.uniform(*OBSTACLE_EXTRA))
        radius = math.hypot(hu, hv)
        clear = (_rotated_rect_distance(cu, cv, hu, hv, yaw, 0.0, 0.0) >= START_CLEARANCE
                 and _rotated_rect_distance(cu, cv, hu, hv, yaw, distance, 0.0)
                 >= GOAL_STAND_RADIUS
                 and all(math.hypot(cu - pu, cv - pv) >= radius + pr + GAP
                         for pu, pv, pr in placed))
        if not clear:
            if i == 0:
                return None  # the one in the way is what the family is about
            continue
        placed.append((cu, cv, radius))
        heights.append(height)
        patches.append(frame.box(cu - hu, cu + hu, cv - hv, cv + hv, height, yaw))
    return patches, {"platforms": len(patches), "platform_heights_m": heights}


def _bearing(rng: np.random.Generator) -> tuple[str, float]:
    """Where the goal is seen from the start heading, and its angle [rad] (left positive)."""
    name = BEARINGS[int(rng.integers(0, len(BEARINGS)))]
    base = {"ahead": 0.0, "beside": math.pi / 2.0 * (1 if rng.integers(0, 2) else -1),
            "behind": math.pi}[name]
    return name, wrap_angle(base + rng.uniform(-BEARING_JITTER, BEARING_JITTER))


def draw_layout(family: str, rng: np.random.Generator, dz_max: float, name: str,
            map_source: str) -> tuple[dict[str, Any], dict[str, Any] | None,
                                      dict[str, Any]] | None:
    """One draw: (document, tiled document or None, info), or None when it breaks a rule."""
    theta = _r(rng.uniform(-math.pi, math.pi))
    bearing, angle = _bearing(rng)
    distance = _uniform(rng, GOAL_DISTANCE_RANGE)
    frame = _Frame(theta)
    info: dict[str, Any] = {"family": family, "bearing": bearing,
                            "bearing_deg": round(math.degrees(angle), 1),
                            "goal_distance_m": distance, "travel_yaw_rad": theta}
    tiled: list[dict[str, Any]] | None = None
    if family == "platforms":
        drawn = _platforms(rng, frame, distance, dz_max)
        if drawn is None:
            return None
        patches, extra = drawn
        info.update(extra)
    else:
        if family == "stairs-up":
            stairs = _stairs_up(rng, distance, (0.8, 2.5))
        elif family == "stairs-up-down":
            stairs = _stairs_up_down(rng, distance, (2.0, 3.0))
        else:  # mixed, mixed-tiled: the same draws
            kind = "up" if rng.integers(0, 2) else "up-down"
            stairs = (_stairs_up(rng, distance, (1.2, 2.5)) if kind == "up"
                      else _stairs_up_down(rng, distance, (2.0, 3.0)))
            info["stairs"] = kind
        if stairs is None:
            return None
        boxes: list[_Box] = []
        if family in ("mixed", "mixed-tiled"):
            drawn_boxes = _boxes_on_steps(rng, stairs, distance, dz_max)
            if drawn_boxes is None:
                return None
            boxes = drawn_boxes
            info["boxes"] = [{"tread": b.level, "rise_m": b.rise,
                              "obstacle": b.rise > dz_max} for b in boxes]
        patches = _stair_patches(frame, stairs, boxes, tiled=family == "mixed-tiled")
        if family == "mixed":
            tiled = _stair_patches(frame, stairs, boxes, tiled=True)
        info.update({"risers_m": stairs.risers, "treads_m": stairs.treads,
                     "stair_width_m": _r(stairs.v1 - stairs.v0)})
    goal = tuple(round(c, 6) for c in frame.point(distance, 0.0))
    start_yaw = round(wrap_angle(theta - angle), 6)
    description = _description(info)
    document = {
        "name": name, "description": description,
        "robot": {"start": [0.0, 0.0, start_yaw]},
        "goal": {"position": [goal[0], goal[1]], "radius": GOAL_RADIUS},
        "map": {"source": map_source, "resolution": 0.01},
        "patch": patches,
    }
    tiled_document = None
    if tiled is not None:
        tiled_document = copy.deepcopy(document)
        tiled_document["patch"] = tiled
    return document, tiled_document, info


def _description(info: dict[str, Any]) -> str:
    text = (f"Generated ({info['family']}): goal {info['goal_distance_m']:.2f} m "
            f"{info['bearing']} ({info['bearing_deg']:+.0f} deg)")
    if "risers_m" in info:
        risers = "/".join(f"{100 * r:+.1f}" for r in info["risers_m"])
        treads = "/".join(f"{100 * t:.0f}" for t in info["treads_m"])
        text += f"; risers {risers} cm, treads {treads or '-'} cm"
    if "boxes" in info:
        text += "; boxes on steps " + "/".join(
            f"{100 * b['rise_m']:.1f} cm" + (" (obstacle)" if b["obstacle"] else "")
            for b in info["boxes"])
    if "platforms" in info:
        text += f"; {info['platforms']} platform(s) taller than dz_max"
    return text


__all__ = ["BEARINGS", "GOAL_RADIUS", "GOAL_STAND_RADIUS", "START_CLEARANCE", "draw_layout"]
