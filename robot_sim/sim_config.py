"""The sim daemon's configuration (``config/sim.toml``) and its scenario lookup."""

from __future__ import annotations

import os
from dataclasses import dataclass, field

from protocol.errors import ConfigError
from protocol.scenario import Scenario, load_scenario
from robot_sim.camera import RENDERERS, RESOLUTIONS
from robot_sim.command_loss import CommandLossParams
from robot_sim.nao import SimParams
from runtime.config import param
from runtime.service import BusConfig


@dataclass
class CameraConfig:
    """The simulated Xtion."""

    enabled: bool = param(True, doc="publish depth frames")
    resolution: str = param("vga", choices=tuple(RESOLUTIONS))
    rate_hz: float = param(30.0, unit="Hz", gt=0.0, le=60.0, doc="frame rate (sim clock)")
    seed: int = param(0, ge=0, doc="noise seed (frames are reproducible in lockstep)")
    noise: bool = param(True, doc="structured-light noise model on")
    renderer: str = param("raycast", choices=RENDERERS,
                          doc="raycast: numba ray caster of the collision shapes; gl (the "
                              "reference): pybullet EGL at VGA, tiny at QVGA; egl; tiny")
    render_threads: int = param(1, ge=0, doc="numba threads of the ray caster and noise "
                                             "(0 = all cores; 1: the daemons share the "
                                             "cores, and idle threads would spin)")
    only_when_subscribed: bool = param(True, doc="skip rendering while nobody listens")


@dataclass
class SimDaemonConfig:
    """Configuration of ``stairs sim serve`` (``config/sim.toml``)."""

    log_level: str = param("INFO", choices=("DEBUG", "INFO", "WARNING", "ERROR"))
    scenario: str = param("", doc="scenario TOML (DESIGN 4.2); required")
    clock: str = param("live", choices=("live", "lockstep"))
    gui: bool = param(False, doc="pybullet GUI window (needs a display)")
    lockstep_resend_s: float = param(0.2, unit="s", gt=0.0,
                                     doc="lockstep: re-send the state this often before "
                                         "the first command")
    lockstep_idle_resend_s: float = param(2.0, unit="s", gt=0.0,
                                          doc="lockstep: re-send after this much silence "
                                              "once commands flow")
    live_command_wait_s: float = param(
        0.01, unit="s", ge=0.0, le=1.0,
        doc="live: longest wait past a period's due time for its command (then the period "
            "runs on the held targets and counts as missing)")
    live_jitter_s: float = param(
        0.002, unit="s", ge=0.0, le=0.01,
        doc="live: a period starting this little past its due time keeps the schedule "
            "(wake-up jitter); later, the schedule restarts from the start")
    physics: SimParams = field(default_factory=SimParams)
    camera: CameraConfig = field(default_factory=CameraConfig)
    command_loss: CommandLossParams = param(
        default_factory=CommandLossParams,
        doc="live: what the robot's driver does when JointCommands stop (robot_sim.command_loss)")
    judge_out: str = param("", doc="write the referee's findings (ground truth: falls, tilt, "
                                   "landings) to this JSON file at exit; '' = no referee")
    move_box: tuple[str, ...] = param(
        default_factory=tuple,
        doc="scripted box moves, each WHEN:PATCH:X,Y[,YAW][@SPEED]: WHEN 2.5s (robot time) or "
            "0.8m (the robot this near the box), PATCH the scenario's [[patch]] index, SPEED "
            "[m/s] (robot_sim.box_motion); empty: the scenario's NAME.moves, if any; "
            "MoveBox messages on the bus move boxes too")
    bus: BusConfig = field(default_factory=lambda: BusConfig(listen=("tcp/127.0.0.1:7449",)))


def resolve_scenario(path: str, base_dir: str = "") -> Scenario:
    """Load the scenario (relative paths: the working directory, then the config's folder)."""
    if not path:
        raise ConfigError("missing: give --scenario FILE or scenario = ... in the config",
                          field="scenario")
    if not os.path.isabs(path) and not os.path.exists(path) and base_dir:
        candidate = os.path.join(base_dir, path)
        if os.path.exists(candidate):
            path = candidate
    return load_scenario(path)


__all__ = ["CameraConfig", "SimDaemonConfig", "resolve_scenario"]
