"""Footstep planner configuration: thesis values (Ch. 3.3.1) as defaults, with units.

Load with ``runtime.config.load_config(PlannerConfig, path, overrides)``; every
field can be set from a TOML file or ``--set section.key=value``.
"""

from __future__ import annotations

import dataclasses
import os
import tomllib
from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from protocol.errors import ConfigError
from runtime.config import load_config, param

if TYPE_CHECKING:
    from runtime.capability import Capability

ALGORITHMS = ("rrt", "anytime", "astar")
CATALOGUE_PRESETS = ("default", "thesis", "custom")
SIDES = ("left", "right")
ANYTIME_REUSE = ("ara", "restart")
ANYTIME_FIRST = ("rrt", "astar")


@dataclass
class FootParams:
    """The sole box and the start stance."""

    length: float = param(0.15, unit="m", gt=0.0, doc="sole box length (NAO v5)")
    width: float = param(0.075, unit="m", gt=0.0, doc="sole box width (NAO v5)")
    nominal_spacing: float = param(0.11, unit="m", gt=0.0,
                                   doc="lateral distance between the sole centres at the start")


@dataclass
class CatalogueParams:
    """The primitive catalogue U: left foot w.r.t. the right support foot (right = mirror).

    ``thesis`` is eq. 3.2 exactly. ``default`` adds two straight steps (yaw 0, at
    the narrower 0.11 m lateral offset) so that the robot climbs stairs whose
    risers span both feet: ``long_step``, which takes a foot from one tread to
    the next (foot centres at least a sole length apart across a riser, plus
    toe clearance), and ``short_step``, with which the other foot joins it a
    little ahead, so that one long and one short step advance the stance by
    one tread (20 cm treads: 0.17 + 0.03 m). ``custom`` uses x, y, yaw. The
    capability contract (``PlannerConfig.capability``) then keeps only what the
    gait walks.
    """

    preset: str = param("default", choices=CATALOGUE_PRESETS)
    # 0.17 m: the shortest step that crosses a full-width riser at all (15 cm sole +
    # 1 cm clearance each side). It is marginal on the simulated NAO:
    # `python -m robot_sim.closed_loop --sweep-riser 0.04 --steps 0.17` and
    # `--sweep-primitives` show tilts of 9-13 deg and landings 1-2 cm off up 2-4 cm
    # risers, and when the planner chains it with another forward step the swing
    # (27-34 cm) is beyond NAO's leg at the gait's CoM height: the capability's
    # swing.length_max forbids that chain.
    long_step: float = param(0.17, unit="m", gt=0.10, le=0.40,
                             doc="the long straight step of the default preset")
    short_step: float = param(0.03, unit="m", ge=0.0, le=0.10,
                              doc="the short straight step of the default preset (0: none)")
    x: tuple[float, ...] = param((-0.06, 0.0, 0.06, 0.08, 0.10), unit="m",
                                 doc="forward offsets (custom preset)")
    y: tuple[float, ...] = param((0.11, 0.12), unit="m", doc="lateral offsets (custom preset)")
    yaw: tuple[float, ...] = param((0.0, 0.2617993877991494), unit="rad",
                                   doc="yaw offsets (custom preset)")

    def validate(self) -> None:
        """Reject an empty or degenerate custom catalogue."""
        if self.preset == "custom":
            for name in ("x", "y", "yaw"):
                if not getattr(self, name):
                    raise ConfigError("must not be empty", field=name)
            if min(self.y) <= 0.0:
                raise ConfigError("lateral offsets must be positive (left of the right foot)",
                                  field="y")


@dataclass
class FeasibilityParams:
    """Requirements R1-R3 (thesis Ch. 3.1.1)."""

    dz_max: float = param(0.045, unit="m", ge=0.0, doc="R1: largest height change per step")
    flatness_tolerance: float = param(0.0, unit="m", ge=0.0,
                                      doc="R2: cells under the sole within this of the footstep "
                                          "height (0 for ground truth, 0.007 for depth maps)")
    footprint_margin: float = param(
        0.0, unit="m", ge=0.0, le=0.05,
        doc="R2: the sole checked grown by this on every side. 0 on exact maps; on maps "
            "from depth the step edges are within one cell, so half a cell keeps the real "
            "heel or toe off a lower level (config/planner.toml)")
    h_min: float = param(0.02, unit="m", gt=0.0, doc="R3: lowest swing apex")
    h_max: float = param(0.07, unit="m", gt=0.0, doc="R3: highest swing apex")
    dh: float = param(0.01, unit="m", gt=0.0, doc="R3: apex increment")
    swing_clearance: float = param(0.01, unit="m", ge=0.0,
                                   doc="R3: horizontal margin around the sole box along the swing")
    swing_tolerance: float | None = param(None, unit="m", ge=0.0,
                                          doc="R3: terrain may reach this far above the sole "
                                              "bottom (map noise); default: flatness_tolerance")
    swing_samples: int = param(31, ge=3, le=1000, doc="R3: phases sampled lift-off to touch-down")
    unknown_blocks_swing: bool = param(True, doc="R3: unknown (NaN) cells count as obstacles")
    body_half_width: float = param(
        0.0, unit="m", ge=0.0, le=0.5,
        doc="body clearance: terrain taller than body_height over the stance, within this "
            "of the stance midpoint sideways (and body_back .. body_front along it), touches "
            "the arms or torso: the stance is refused. NAO v5 standing (StandInit arms, "
            "config/robots/nao_v5.urdf collision shapes): forearms and wrists reach 0.176 m "
            "to each side, 0.248 m above the soles at the lowest. 0: off (the thesis)")
    body_back: float = param(0.07, unit="m", ge=0.0, le=0.5,
                             doc="body clearance: the box reaches this far behind the "
                                 "midpoint (NAO's torso: 0.075 m)")
    body_front: float = param(0.15, unit="m", ge=0.0, le=0.5,
                              doc="body clearance: the box reaches this far ahead of the "
                                  "midpoint (NAO's wrists: 0.129 m)")
    body_height: float = param(0.22, unit="m", gt=0.0,
                               doc="body clearance: terrain this far above the higher foot "
                                   "of the stance reaches the body (NAO's wrists: 0.248 m)")

    @property
    def swing_margin(self) -> float:
        """R3 height tolerance in use [m]."""
        return self.flatness_tolerance if self.swing_tolerance is None else self.swing_tolerance

    def validate(self) -> None:
        """The apex range must not be empty."""
        if self.h_max < self.h_min:
            raise ConfigError(f"must be >= h_min ({self.h_min} m), got {self.h_max} m",
                              field="h_max")


@dataclass
class CostParams:
    """What a step costs beyond its count (``runtime.planning.step_cost``).

    Every term is in steps: a plan minimises steps plus the turning, reversals,
    backward and sideways travel and height change a person would avoid, so
    it goes straight where it can.
    """

    step: float = param(1.0, gt=0.0, doc="every step (the unit)")
    turn: float = param(1.0, unit="1/rad", ge=0.0, doc="per radian the moving foot rotates")
    turn_reversal: float = param(1.0, ge=0.0,
                                 doc="a step turning the other way than the step before")
    reversal: float = param(1.0, ge=0.0, doc="backward after forward, or forward after backward")
    backward: float = param(5.0, unit="1/m", ge=0.0,
                            doc="per metre the foot lands behind the support foot")
    lateral: float = param(5.0, unit="1/m", ge=0.0,
                           doc="per metre the foot lands off the nominal spacing sideways")
    height: float = param(2.0, unit="1/m", ge=0.0, doc="per metre the moving foot rises or drops")


@dataclass
class RrtParams:
    """Algorithm 1."""

    alpha: float = param(1.0, unit="m/rad", gt=0.0, doc="weight of |theta_p| in gamma")
    # 20000: the thesis gives no value; with 10000 one seed in 50 missed on the map from
    # depth (bench/planning.py), with 20000 none (the median is unchanged)
    i_max: int = param(20000, ge=1, doc="iteration limit")
    exploitation_probability: float = param(0.1, ge=0.0, le=1.0,
                                            doc="share of samples drawn from the goal region "
                                                "(the thesis gives no value; 0.1 measured best "
                                                "around obstacles, see bench/planning.py)")
    first_support: str = param("left", choices=SIDES,
                               doc="support foot of the root stance (thesis: v_ini = (f_L, f_R))")
    jit: bool = param(True, doc="compiled loop; false runs the readable Python loop (same "
                                "result per seed, about 10x slower)")


@dataclass
class AnytimeParams:
    """Anytime planning: Algorithm 1 to a first plan, then weighted A* passes that improve it.

    The budget is counted, not timed: ``rrt.i_max`` iterations for the first
    plan and ``expansions`` A* expansions for the improvements, so a plan
    depends only on the map, start, goal, seed and configuration. ``time_cap``
    is a safety net for a machine far slower than expected; a plan it cuts is
    marked (``PlanStats.capped``) and the daemon logs it.
    """

    def validate(self) -> None:
        """Weights of at least 1."""
        if any(w < 1.0 for w in self.weights):
            raise ConfigError(f"must all be >= 1, got {list(self.weights)}", field="weights")

    expansions: int = param(20000, ge=0, doc="A* expansions after the first plan, over all "
                                             "passes (the improvement budget)")
    # (2, 1.5, 1.2, 1) with reuse "ara": bench/planning.py --quick, 30000 expansions, the
    # cost against A*'s at most 1.06 over its 20 maps (obstacle-avoidance 1.20 -> 1.06); with
    # (3, 2, 1.5) the w = 3 pass alone spent 12500 expansions on a plan 1.2 x A*'s: the
    # heuristic is about 0.65 x the cost to go there, so w = 2 already searches greedily
    weights: tuple[float, ...] = param((2.0, 1.5, 1.2, 1.0),
                                       doc="weighted A* passes after the first plan, each "
                                           "bounded by the best so far (f = g + w h; 1 is "
                                           "plain A*: optimal)")
    first: str = param(
        "rrt", choices=ANYTIME_FIRST,
        doc="what finds the first plan: \"rrt\", Algorithm 1 (rrt.i_max iterations; then the "
            "passes improve it), or (ours) \"astar\": the passes themselves, weighted A* "
            "from w = weights[0] (ARA*), Algorithm 1 only if they find no plan within "
            "expansions. A* proves most plans optimal in a few ms; Algorithm 1 took 300 ms "
            "of each on stair-climbing-unknown, which the robot stood through")
    lattice_after: int = param(1000, ge=0, doc="expansions with the cheap heuristic before "
                                                "the steps-to-go lattice is built")
    reuse: str = param("ara", choices=ANYTIME_REUSE,
                       doc="how a pass builds on the earlier ones: \"ara\" goes on from their "
                           "open and improved states (ARA*), \"restart\" reopens every state "
                           "seen (restarting weighted A*)")
    time_cap: float = param(5.0, unit="s", gt=0.0,
                            doc="safety cap on the planning thread's CPU time (a loaded host "
                                "stretches the wall time, not this); a plan it cuts is logged")


@dataclass
class AstarParams:
    """A* over the same catalogue and checks (optimal step count)."""

    max_expansions: int = param(200000, ge=1, doc="give up after this many expanded stances")
    position_quantum: float = param(0.02, unit="m", gt=0.0,
                                    doc="stances whose feet agree this closely are one state")
    yaw_quantum: float = param(0.1, unit="rad", gt=0.0, doc="the same for the feet's yaw")
    lattice_max_states: int = param(4_000_000, ge=0,
                                    doc="build the steps-to-go lattice (the heuristic's "
                                        "tightest part) only up to this many (side, yaw, cell) "
                                        "states: a size, not a time, so plans stay "
                                        "reproducible")
    lattice_horizon: float = param(
        0.0, ge=0.0, doc="the lattice and per-foot tables only as far as this many times the "
                         "start's cost to go (plus lattice_margin): the states beyond get that "
                         "horizon, still a lower bound (dial_kernels). Replans use it (their "
                         "tables were 4-6 s of a replan); 0: the whole map")
    lattice_margin: float = param(4.0, ge=0.0,
                                  doc="the horizon reaches at least this many step costs past "
                                      "the start's cost to go")


@dataclass
class PlannerConfig:
    """Everything the footstep planner reads."""

    algorithm: str = param("rrt", choices=ALGORITHMS, doc="rrt (thesis), anytime, astar")
    capability: str = param("", doc="capability contract every planned step satisfies "
                                    "(config/capability.toml, runtime.capability), relative to "
                                    "this file's folder; '' plans with R1-R3 and the catalogue "
                                    "alone")
    goal_radius: float = param(0.10, unit="m", gt=0.0, doc="goal circle (Ch. 5.4-5.5)")
    foot: FootParams = param(default_factory=FootParams)
    catalogue: CatalogueParams = param(default_factory=CatalogueParams)
    feasibility: FeasibilityParams = param(default_factory=FeasibilityParams)
    cost: CostParams = param(default_factory=CostParams)
    rrt: RrtParams = param(default_factory=RrtParams)
    anytime: AnytimeParams = param(default_factory=AnytimeParams)
    astar: AstarParams = param(default_factory=AstarParams)


@dataclass(frozen=True)
class PlanningSetup:
    """What a planner needs from a configuration file: its config, capability and seed."""

    config: PlannerConfig
    capability: Capability | None
    seed: int | None  # the daemon's seed when the file is a planner daemon's


def _daemon_override(text: str, daemon_keys: set[str]) -> str:
    """A ``--set`` for a daemon file: planner keys go to its ``[planner]`` table.

    Keys of the daemon's own fields (``seed``, ``mapping...``) stay as they are.
    """
    key = text.split("=", 1)[0].strip()
    return text if key.split(".", 1)[0] in daemon_keys else f"planner.{text}"


def load_planning(path: str | os.PathLike[str] | None,
                  overrides: Iterable[str] = ()) -> PlanningSetup:
    """Read a planner configuration: a planner file, or the planner daemon's own file.

    A file with a ``[planner]`` table is the planner daemon's (``config/planner.toml``):
    it is validated as the daemon validates it and its ``[planner]`` table and
    ``seed`` are used, so ``stairs plan --config config/planner.toml`` plans exactly
    as the daemon does. The capability file it names is loaded relative to the
    configuration file's folder.
    """
    from runtime.capability import load_capability, resolve

    overrides = list(overrides)
    table: dict[str, Any] = {}
    if path is not None:
        try:
            with open(path, "rb") as handle:
                table = tomllib.load(handle)
        except (OSError, tomllib.TOMLDecodeError):
            table = {}  # load_config reports it, naming the file
    base_dir = os.path.dirname(os.path.abspath(path)) if path is not None else ""
    seed: int | None = None
    if isinstance(table.get("planner"), dict):
        from runtime.daemons.planner import PlannerDaemonConfig

        keys = {f.name for f in dataclasses.fields(PlannerDaemonConfig)}
        daemon = load_config(PlannerDaemonConfig, path,
                             [_daemon_override(o, keys) for o in overrides])
        config, seed = daemon.planner, daemon.seed
    else:
        config = load_config(PlannerConfig, path, overrides)
    capability = (load_capability(resolve(config.capability, base_dir)) if config.capability
                  else None)
    return PlanningSetup(config=config, capability=capability, seed=seed)
