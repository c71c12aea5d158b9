"""The gait daemon's configuration record (``config/gait.toml``)."""

from __future__ import annotations

from dataclasses import dataclass

from protocol.errors import ConfigError
from runtime.config import param
from runtime.estimation import EstimatorParams
from runtime.gait.acceptance import PlanLimits
from runtime.gait.controller import ControllerParams
from runtime.service import BusConfig

_TIMING_TOLERANCE = 1e-9  # [s] round-off allowed between the gait's timing and the capability's


@dataclass
class GaitDaemonConfig:
    """Configuration of the gait daemon (``config/gait.toml``).

    The step timing and control period the gait runs
    (``controller.gait.timing``) must be the capability's ``[timing]``
    (``limits.capability``): the planner stamps every plan with it and the gait
    refuses a plan of any other, so a gait file that differs is refused at
    start (one line naming the field), not by refusing every plan later.
    """

    bus: BusConfig = param(default_factory=BusConfig)
    log_level: str = param("INFO", choices=("DEBUG", "INFO", "WARNING", "ERROR"))
    controller: ControllerParams = param(default_factory=ControllerParams)
    limits: PlanLimits = param(default_factory=PlanLimits)
    start: tuple[float, float, float, float] = param(
        (0.0, 0.0, 0.0, 0.0), unit="m, m, m, rad",
        doc="initial pose estimate: sole midpoint (x, y, z, yaw) where the robot stands")
    state_timeout_s: float = param(
        0.5, unit="s", gt=0.0,
        doc="no RobotState this long while walking: the walk stops after the step in "
            "progress once states arrive again (without them there is no tick)")
    status_rate_hz: float = param(5.0, unit="Hz", gt=0.0)
    gait_state_rate_hz: float = param(50.0, unit="Hz", gt=0.0)
    estimator: EstimatorParams = param(
        default_factory=EstimatorParams,
        doc="the on-board base pose estimate published on base_pose (runtime.estimation)")
    command_gap_s: float = param(
        0.3, unit="s", gt=0.0,
        doc="the robot's clock ran this long between two ticks while walking (the control "
            "loop stalled: no command for that long): the robot's driver has taken its safe "
            "posture (robot_sim: command_loss.timeout_s); the walk is failed and the joints "
            "held where they come to rest")
    ready_posture: bool = param(
        True, doc="(ours) while no plan has come yet, bend to the walking height (the CoM at "
                  "the MPC's start, soles fixed; runtime.gait.ready), as NAO's walking "
                  "engines do: from the simulated NAO's spawn posture (1.2 cm higher) the first "
                  "plan's prepare phase took 0.45 s more before its first step")
    stop_when_planner_lost: bool = param(
        True, doc="the planner's liveliness token gone mid-walk (planner dead, link cut): "
                  "finish the step in progress and stop in double support")

    def validate(self) -> None:
        """The gait runs the capability's step timing and control period (one source)."""
        ours = self.controller.gait.timing
        agreed = self.limits.contract.timing
        for name in ("single_support", "double_support", "control_period"):
            value, expected = getattr(ours, name), getattr(agreed, name)
            if abs(value - expected) > _TIMING_TOLERANCE:
                raise ConfigError(
                    f"{value} s, but the capability's [timing] ({self.limits.capability}) "
                    f"says {expected} s: the planner stamps its plans with that, the gait "
                    "would refuse them all", field=f"controller.gait.timing.{name}")


__all__ = ["GaitDaemonConfig"]
