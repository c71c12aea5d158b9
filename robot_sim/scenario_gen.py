"""Seeded World of Stairs scenarios for the robustness benchmark (DESIGN 4.2 documents).

``generate(family, rng, check)`` draws a scenario from a numpy ``Generator``
and returns it as a scenario document (the dict a DESIGN 4.2 TOML file decodes
to), the parsed :class:`protocol.scenario.Scenario` and what was drawn;
:func:`robot_sim.scenario_toml.scenario_toml` writes the document as TOML.
Nothing here reads files or clocks: the same generator state gives the same
scenario. One draw of the geometry is :func:`robot_sim.scenario_layout.draw_layout`;
this module redraws until the rules below hold.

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
around it (:data:`robot_sim.scenario_layout.START_CLEARANCE`); the goal
circle lies on one level with room to stand anywhere in it
(:data:`robot_sim.scenario_layout.GOAL_STAND_RADIUS`). Finally the goal
must be reachable under the planner's rules on the ground-truth map: the
planner of :mod:`runtime.planning` finds a plan with the given configuration
(see :func:`reachability_config`), or the whole scenario is drawn again from
the same generator, so the result is still one scenario per seed.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from protocol.errors import InputError, ScenarioError
from protocol.scenario import Scenario, parse_scenario
from robot_sim.scenario_layout import GOAL_STAND_RADIUS, START_CLEARANCE, draw_layout
from runtime.capability import Capability
from runtime.planning.config import PlannerConfig
from runtime.planning.model import Goal
from runtime.planning.planner import Planner

FAMILIES = ("stairs-up", "stairs-up-down", "platforms", "mixed", "mixed-tiled")
MAP_SOURCES = ("ground-truth", "depth")

MAX_LAYOUTS = 5000  # geometric draws (cheap) before giving up
MAX_CHECKS = 25  # reachability checks (planner runs, ~0.1 s each) before giving up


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
        drawn = draw_layout(family, rng, dz_max, name or f"generated-{family}", map_source)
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


__all__ = ["FAMILIES", "MAP_SOURCES", "Generated", "GenerationError", "generate", "plan_steps",
           "reachability_config", "refusal_error"]
