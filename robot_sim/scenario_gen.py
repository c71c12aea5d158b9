"""Seeded World of Stairs scenarios for the robustness benchmark (DESIGN 4.2 documents).

``generate(family, rng, check)`` draws a scenario from a numpy ``Generator``
and returns it as a scenario document (the dict a DESIGN 4.2 TOML file decodes
to), the parsed :class:`protocol.scenario.Scenario` and what was drawn;
:func:`scenario_toml` writes the document as TOML. Nothing here reads files or
clocks: the same generator state gives the same scenario.

Families (every geometry is laid out in a *travel frame*: u from the start
towards the goal, v to its left; the robot starts at the world origin):

* ``stairs-up``: full-width stairs (0.8-2.5 m wide) of 1-5 risers of 1-4 cm
  and treads of 20-60 cm, the goal on the top landing.
* ``stairs-up-down``: 1-3 risers up, a top tread, down again to the floor,
  the goal on the floor beyond; 2-3 m wide, so that going over is shorter
  than going round.
* ``platforms``: a flat floor with 1-4 platforms taller than the planner's
  ``dz_max`` (obstacles), the first one across the straight line to the goal.
* ``mixed``: stairs (up, or up and down) with 1-2 boxes standing on steps,
  low (1-4 cm, one more step up) or tall (an obstacle on the tread). Written as
  DESIGN 4.2 allows it, a box overlapping the tread it stands on.
* ``mixed-tiled``: the same worlds as ``mixed`` from the same draws, each tread
  under a box cut into non-overlapping pieces around it (identical terrain),
  for scenario contracts that refuse overlapping patches of different heights.

In every family the goal is 1-2 m from the start, ahead of the robot, beside
it or behind it (the start yaw is drawn relative to the travel direction,
within 20 deg of 0, +-90 or 180 deg); the start stance has a clear floor
around it (:data:`START_CLEARANCE`); the goal circle lies on one level with
room to stand anywhere in it (:data:`GOAL_STAND_RADIUS`). Finally the goal
must be reachable under the planner's rules on the ground-truth map: the
planner of :mod:`runtime.planning` finds a plan with the given configuration
(see :func:`reachability_config`), or the whole scenario is drawn again from
the same generator, so the result is still one scenario per seed.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from protocol.errors import InputError, ScenarioError
from protocol.scenario import Scenario, parse_scenario
from runtime.angles import wrap_angle
from runtime.capability import Capability
from runtime.planning.config import PlannerConfig
from runtime.planning.model import Goal
from runtime.planning.planner import Planner

FAMILIES = ("stairs-up", "stairs-up-down", "platforms", "mixed", "mixed-tiled")
BEARINGS = ("ahead", "beside", "behind")
MAP_SOURCES = ("ground-truth", "depth")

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
MAX_LAYOUTS = 5000  # geometric draws (cheap) before giving up
MAX_CHECKS = 25  # reachability checks (planner runs, ~0.1 s each) before giving up
ROUND_M = 4  # decimals [m] of the drawn dimensions (0.1 mm): readable files


class GenerationError(InputError):
    """No scenario of the family passed the checks within the draw limits."""


def refusal_error(generated: Generated) -> ScenarioError:
    """The one-line error for a generated document the scenario contract refuses."""
    return ScenarioError(f"{generated.info.get('refused', 'refused')}: the scenario contract "
                         f"refuses boxes standing on steps as overlapping patches "
                         f"('mixed-tiled' is the same world without overlaps)", field="family")


@dataclass(frozen=True)
class Generated:
    """One generated scenario.

    Attributes:
        document: The DESIGN 4.2 document (what the TOML file decodes to).
        scenario: The same, parsed; None when the scenario contract refuses the
            document (``mixed`` where overlapping patches are not accepted).
        terrain: A parsed scenario with the same terrain that the contract
            accepts (the tiled form for ``mixed``), on which reachability was checked.
        info: What was drawn (family, bearing, risers, ...), JSON-friendly.
    """

    document: dict[str, Any]
    scenario: Scenario | None
    terrain: Scenario
    info: dict[str, Any] = field(default_factory=dict)


def reachability_config(planner: PlannerConfig, catalogue: str = "default") -> PlannerConfig:
    """The planner's rules as ``stairs sim run`` applies them to a ground-truth map.

    R1-R3 come from ``planner`` (``dz_max``, apex range, foot, swing checks); the
    map is exact, so the R2 flatness tolerance and footprint margin are 0, as the
    stack sets them for ground-truth scenarios (:mod:`robot_sim.scenario_run`). The search
    is Algorithm 1 (RRT, seed 0, ``rrt.i_max`` iterations): a plan it finds proves
    the goal reachable, it is deterministic, and on these maps it takes tens of
    milliseconds where plain A* needs seconds to tens of seconds (measured on
    generated scenarios with turns). ``catalogue`` is the primitive preset:
    ``default`` (eq. 3.2 plus the 17 cm straight step) is the least the project
    ships that crosses a riser spanning both feet; eq. 3.2 alone (``thesis``) never
    does, its longest step being shorter than a sole (A*: no plan in 200000
    expansions on 1-3 cm full-width risers).
    """
    feasibility = replace(planner.feasibility, flatness_tolerance=0.0, footprint_margin=0.0)
    return replace(planner, algorithm="rrt", feasibility=feasibility,
                   catalogue=replace(planner.catalogue, preset=catalogue))


# --- geometry in the travel frame --------------------------------------------------------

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


def _layout(family: str, rng: np.random.Generator, dz_max: float, name: str,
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


def _stand_ok(scenario: Scenario) -> bool:
    """Start disc on the floor; the goal's standing disc on one level (sampled at 1 cm)."""
    r = np.arange(-GOAL_STAND_RADIUS, GOAL_STAND_RADIUS + 1e-9, 0.01)
    du, dv = np.meshgrid(r, r)
    inside = du * du + dv * dv <= GOAL_STAND_RADIUS ** 2
    gx, gy = scenario.goal_position
    goal_heights = scenario.ground_height(gx + du[inside], gy + dv[inside])
    if np.ptp(goal_heights) > 0.0:
        return False
    s = np.arange(-START_CLEARANCE, START_CLEARANCE + 1e-9, 0.01)
    su, sv = np.meshgrid(s, s)
    disc = su * su + sv * sv <= START_CLEARANCE ** 2
    sx, sy, _ = scenario.start
    return bool(np.all(scenario.ground_height(sx + su[disc], sy + sv[disc]) == 0.0))


def plan_steps(scenario: Scenario, config: PlannerConfig,
               capability: Capability | None = None) -> int | None:
    """Footsteps of a plan to the scenario's goal on its ground-truth map, or None.

    ``capability``: what the robot walks (the planner daemon's contract); a plan
    must keep to it, as the daemon's do.
    """
    planner = Planner(scenario.rasterise(), config, capability)
    try:
        start = planner.start_stance(*scenario.start)
    except ValueError:
        return None
    gx, gy = scenario.goal_position
    result = planner.plan(start, Goal(gx, gy, scenario.goal_radius), seed=0)
    return len(result.footsteps) if result.ok else None


def generate(family: str, rng: np.random.Generator, check: PlannerConfig | None, *,
             name: str = "", map_source: str = "ground-truth",
             capability: Capability | None = None) -> Generated:
    """Draw one scenario of ``family`` from ``rng``; redraw until every rule holds.

    Args:
        family: One of :data:`FAMILIES`.
        rng: The generator; its state alone decides the scenario.
        check: Planner configuration of the reachability check (usually
            :func:`reachability_config`); None skips the check (tests of the layout).
        name: The scenario's name (default ``generated-FAMILY``).
        map_source: ``ground-truth`` or ``depth`` (the planner's map in a run).
        capability: The robot's capability contract the check's plan keeps to
            (None: R1-R3 alone).

    Raises:
        InputError: An unknown family or map source.
        GenerationError: Nothing passed within :data:`MAX_LAYOUTS` draws and
            :data:`MAX_CHECKS` reachability checks.

    A ``mixed`` document the scenario contract refuses (overlapping patches of
    different heights) comes back with ``scenario`` None and the contract's
    reason in ``info["refused"]``; ``mixed-tiled`` is the same world without overlaps.
    """
    if family not in FAMILIES:
        raise InputError(f"unknown family {family!r} (one of {', '.join(FAMILIES)})",
                         field="family")
    if map_source not in MAP_SOURCES:
        raise InputError(f"must be one of {MAP_SOURCES}, got {map_source!r}", field="map")
    dz_max = (check or PlannerConfig()).feasibility.dz_max
    checks = 0
    for draw in range(1, MAX_LAYOUTS + 1):
        drawn = _layout(family, rng, dz_max, name or f"generated-{family}", map_source)
        if drawn is None:
            continue
        document, tiled_document, info = drawn
        terrain = parse_scenario(tiled_document if tiled_document is not None else document)
        if not _stand_ok(terrain):
            continue
        if check is not None:
            checks += 1
            steps = plan_steps(terrain, check, capability)
            if steps is None:
                if checks >= MAX_CHECKS:
                    break
                continue
            info["check_steps"] = steps
        info.update({"draws": draw, "checks": checks})
        scenario: Scenario | None = terrain
        if tiled_document is not None:
            try:
                scenario = parse_scenario(document)
            except ScenarioError as exc:
                scenario = None
                info["refused"] = str(exc)
        return Generated(document=document, scenario=scenario, terrain=terrain, info=info)
    raise GenerationError(f"no {family} scenario passed the checks in {MAX_LAYOUTS} draws and "
                          f"{checks} reachability checks", field="family")


# --- TOML ------------------------------------------------------------------------------

def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        number = float(value)
        if not math.isfinite(number):
            raise ValueError(f"not a finite number: {value}")
        return repr(number)  # shortest text that reads back as the same float
    if isinstance(value, str):
        # a TOML basic string; JSON's escapes are TOML's for these characters
        escaped = value.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")
        return f'"{escaped}"'
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} as a TOML value")


def scenario_toml(document: dict[str, Any], comments: tuple[str, ...] = ()) -> str:
    """The document as a DESIGN 4.2 TOML file (``tomllib.loads`` gives it back exactly)."""
    lines = [f"# {c}" for c in comments]
    tables = [key for key, value in document.items() if isinstance(value, dict)]
    arrays = [key for key, value in document.items()
              if isinstance(value, list) and value and isinstance(value[0], dict)]
    for key, value in document.items():
        if key not in tables and key not in arrays:
            lines.append(f"{key} = {_toml_value(value)}")
    for key in tables:
        lines += ["", f"[{key}]"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in document[key].items()]
    for key in arrays:
        for table in document[key]:
            lines += ["", f"[[{key}]]"]
            lines += [f"{k} = {_toml_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


__all__ = ["BEARINGS", "FAMILIES", "Generated", "GenerationError", "generate", "plan_steps",
           "reachability_config", "refusal_error", "scenario_toml"]
