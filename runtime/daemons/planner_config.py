"""The planner daemon's configuration records (``config/planner.toml``)."""

from __future__ import annotations

from dataclasses import dataclass

from runtime.config import param
from runtime.mapping.config import MappingConfig
from runtime.planning.config import PlannerConfig
from runtime.service import BusConfig


@dataclass
class ReplanConfig:
    """Mapping and replanning while the robot walks (``[replan]``)."""

    enabled: bool = param(True, doc="follow each walk: replan from a stance ahead when the "
                                    "map, the landings or the staging call for it")
    lead_steps: int = param(3, ge=1, le=10,
                            doc="a new plan starts this many steps after the one under way "
                                "(the robot walks on while it is planned and checked)")
    on_landing: bool = param(
        False, doc="replan when a foot lands off its plan by the robot's estimate. Off: the "
                   "gait places each step relative to where it believes its feet are (the "
                   "plan), not where the estimate puts them, so a plan moved to the estimate "
                   "lands as far off the plan as before (seeds 1016 and 1019 of "
                   "bench/robustness: 12.7 and 13.9 mm with it); it needs the gait to take "
                   "the estimate as its frame")
    landing_tolerance: float = param(0.01, unit="m", gt=0.0,
                                     doc="a foot landed this far from its planned pose "
                                         "(estimated: BasePose and the leg's kinematics): "
                                         "replan from where the feet are")
    explore: bool = param(True, doc="a goal not on the known map is walked to in stages: "
                                    "each plans to the known place nearest to it "
                                    "(runtime.planning.exploration) and is replanned as "
                                    "cells come in")
    staging_reach: float = param(1.5, unit="m", gt=0.0,
                                 doc="a staging point lies at most this far from the robot")
    staging_progress: float = param(0.05, unit="m", ge=0.0,
                                    doc="a new staging plan replaces the one walked only "
                                        "when its end is this much nearer to the goal")
    max_replans: int = param(200, ge=0, doc="replans per goal at most")
    staging_budget: int = param(4000, ge=100,
                                doc="rrt.i_max and anytime.expansions of a plan to a staging "
                                    "point (a stage is short; a failed one must fail fast: "
                                    "the robot walks on meanwhile)")
    staging_candidates: int = param(3, ge=1, le=10,
                                    doc="staging points tried, nearest to the goal first")
    budget: int = param(
        6000, ge=0,
        doc="rrt.i_max and anytime.expansions of a replan while walking (counted: the plan "
            "still depends only on map, start, goal, seed and configuration). A replan has "
            "the lead steps' time to reach the gait: the full [planner] budget took 8.5 s of "
            "search at a load of 19 (bench/explore.py); a replan that finds nothing within "
            "it is tried once more with the full budget. 0: the full budget always")
    lattice_horizon: float = param(
        1.5, ge=0.0,
        doc="planner.astar.lattice_horizon of replans and staging plans: their lattice and "
            "per-foot tables reach 1.5 times the start's cost to go, not the whole map (the "
            "whole map's were 4.2-6.2 s of 5.6-16.5 s replans at a load of 10-19, "
            "bench/explore.py); 0: the [planner]'s own")


@dataclass
class PlannerDaemonConfig:
    """Configuration of the planning daemon (``config/planner.toml``)."""

    bus: BusConfig = param(default_factory=BusConfig)
    log_level: str = param("INFO", choices=("DEBUG", "INFO", "WARNING", "ERROR"))
    map_source: str = param("depth", choices=("depth", "file"),
                            doc="depth: build the map from the camera; file: use map_file")
    map_file: str = param("", doc="DESIGN 4.1 .npz used when map_source = 'file'")
    mapping: MappingConfig = param(default_factory=MappingConfig)
    planner: PlannerConfig = param(default_factory=PlannerConfig)
    replan: ReplanConfig = param(default_factory=ReplanConfig)
    min_frames: int = param(10, ge=0, doc="depth frames fused before a goal is planned")
    frames_timeout_s: float = param(20.0, unit="s", gt=0.0,
                                    doc="give up waiting for min_frames after this long")
    seed: int = param(0, ge=0, doc="planner seed (deterministic plans per goal)")
    ack_timeout_s: float = param(5.0, unit="s", gt=0.0, doc="wait for the robot's PlanAck")
    gait_state_wait_s: float = param(3.0, unit="s", ge=0.0,
                                     doc="a goal without a recent GaitState (a planner just "
                                         "started, a link just restored) waits this long "
                                         "for one")
    gait_state_max_age_s: float = param(
        0.5, unit="s", gt=0.0, doc="a GaitState older than this is stale: the robot may have "
                                   "moved since (the gait daemon sends them at 50 Hz)")
    plan_stall_s: float = param(15.0, unit="s", gt=0.0,
                                doc="a plan running longer than this counts as hung: the "
                                    "watchdog is no longer fed (anytime plans stop at "
                                    "planner.anytime.time_cap of CPU time); past it in "
                                    "wall time a plan whose thread still computes is not "
                                    "(a loaded host), one past it in CPU time is")
    goal_queue: int = param(8, ge=1, le=1024, doc="goals waiting to be planned; a newer one "
                                                  "pushes the oldest out (refused, counted)")
    fill_shadows: int = param(
        3, ge=0, le=20, doc="[cells] unknown runs this short between known cells take the "
                            "lower height before planning (the strip a step down hides "
                            "below its edge; runtime.mapping.shadows); 0 = off")
    camera_pose: str = param(
        "base_pose", choices=("base_pose", "frame"),
        doc="where a depth frame was seen from: base_pose: the robot's estimate (the gait's "
            "BasePose) at the frame's capture stamp, through the head joints of the "
            "RobotState of that tick; frame: the pose the frame carries (synthetic frames)")
    pose_history_s: float = param(2.0, unit="s", gt=0.0, doc="base poses kept for look-up")
    pose_wait_s: float = param(0.2, unit="s", ge=0.0,
                               doc="a frame newer than the newest pose waits this long for it "
                                   "(then dropped, counted: frames_unposed)")

    def validate(self) -> None:
        """A file map needs a file."""
        from protocol.errors import ConfigError

        if self.map_source == "file" and not self.map_file:
            raise ConfigError("map_source = 'file' needs map_file", field="map_file")


__all__ = ["PlannerDaemonConfig", "ReplanConfig"]
