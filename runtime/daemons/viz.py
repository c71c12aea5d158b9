"""The Rerun bridge: subscribes to every key of the robot and logs it to Rerun.

It only listens, so it can join or leave a running stack at any time. Messages
are logged on the ``sim_time`` timeline taken from the robot's own clock
(``RobotState`` ticks) so a lockstep run replays at sim speed. Heavy items are
decimated by rate, never queued: a depth frame that is not due is dropped
before it is decoded. The robot is drawn from its URDF (``runtime.viz.robot_model``)
at its own state estimate and encoder angles.

It writes ``recording`` and, with ``viewer``, streams live to a Rerun viewer
it starts (``spawn``: a window; ``serve``: a web page) or one already running
(``connect``), see ``runtime.viz.viewer``.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from protocol import (
    CONTROL_PERIOD_S,
    DepthFrame,
    ElevationMap,
    Envelope,
    ExecutionStatus,
    FootstepPlan,
    GaitState,
    Goal,
    GoalReply,
    Message,
    PlanAck,
    PlannerTree,
    RobotState,
)
from runtime.config import param
from runtime.daemons.base import BusDaemon
from runtime.service import BusConfig
from runtime.viz.rerun_log import RerunLog
from runtime.viz.robot_model import RobotModel
from runtime.viz.skeleton import Skeleton
from runtime.viz.viewer import VIEWER_MODES, Viewer, ViewerError, grpc_url

ROBOT_URDF = Path(__file__).resolve().parents[2] / "config" / "robots" / "nao_v5.urdf"
FLUSH_PERIOD_S = 0.1  # [s] wall time between sends of the buffered states (RerunLog.flush)


@dataclass
class VizConfig:
    """Configuration of the Rerun bridge (``config/viz.toml``)."""

    bus: BusConfig = param(default_factory=BusConfig)
    log_level: str = param("INFO", choices=("DEBUG", "INFO", "WARNING", "ERROR"))
    recording: str = param("out/live.rrd", doc="where to write the .rrd ('' = none)")
    viewer: str = param("none", choices=VIEWER_MODES,
                        doc="live viewer: spawn a window, connect to viewer_url, serve a web page")
    viewer_url: str = param(grpc_url(9876), doc="the running viewer of viewer = connect")
    viewer_port: int = param(9876, ge=1, le=65535, doc="gRPC port of a spawned/served viewer")
    web_port: int = param(9090, ge=1, le=65535, doc="HTTP port of the served web viewer")
    depth_rate_hz: float = param(5.0, unit="Hz", gt=0.0, doc="depth images logged at most")
    state_rate_hz: float = param(50.0, unit="Hz", gt=0.0, doc="robot/gait states logged at most")
    skeleton_rate_hz: float = param(
        2.0, unit="Hz", ge=0.0,
        doc="joint-to-joint lines (hidden in the default layout; 1.7 ms each), 0 = none")
    urdf: str = param(str(ROBOT_URDF), doc="robot model drawn from RobotState ('' = none)")


def tilt_deg(quaternion_xyzw: np.ndarray) -> float:
    """Angle [deg] between the body z axis and the world z axis."""
    x, y = float(quaternion_xyzw[0]), float(quaternion_xyzw[1])
    return float(np.degrees(np.arccos(np.clip(1.0 - 2.0 * (x * x + y * y), -1.0, 1.0))))


class VizBridge(BusDaemon):
    """Bus -> Rerun."""

    def __init__(self, config: VizConfig, **kwargs: Any) -> None:
        super().__init__("viz", config.bus, **kwargs)
        self.config = config
        self.rr: RerunLog | None = None
        self.viewer: Viewer | None = None
        self._lock = threading.Lock()  # RerunLog is used from several zenoh threads
        self._sim_time = 0.0  # [s] from the robot's tick counter
        self.robot = RobotModel(config.urdf) if config.urdf else None
        self.skeleton = Skeleton(config.urdf) if config.urdf and config.skeleton_rate_hz else None
        self._last_logged: dict[str, float] = {}

    def setup_bus(self) -> None:
        """Start or reach the viewer, open the recording and subscribe to everything."""
        config = self.config
        path = config.recording or None
        try:
            self.viewer = Viewer.start(config.viewer, url=config.viewer_url,
                                       grpc_port=config.viewer_port, web_port=config.web_port)
        except ViewerError as exc:  # bad set-up, not a crash: one line, exit 2
            self.log.error("%s", exc)
            raise SystemExit(2) from None
        self.rr = RerunLog("stairs", path=path, grpc_url=self.viewer.url, robot=self.robot)
        handlers: list[tuple[str, Any]] = [
            (self.keys.robot_state, RobotState), (self.keys.gait_state, GaitState),
            (self.keys.map, ElevationMap), (self.keys.plan, FootstepPlan),
            (self.keys.planner_tree, PlannerTree), (self.keys.plan_ack, PlanAck),
            (self.keys.execution_status, ExecutionStatus),
        ]
        for key, message_type in handlers:
            self.b.subscribe(key, message_type, self._on_message)
        self.b.subscribe(self.keys.depth, DepthFrame, self._on_message,
                         wanted=lambda: self._is_due("depth", config.depth_rate_hz))
        self.log.info("recording to %s%s", path or "no file",
                      f", live to {self.viewer.url}" if self.viewer.url else "")
        if self.viewer.page:
            self.log.info("web viewer: open %s", self.viewer.page)

    def step(self) -> None:
        """Send the buffered states ten times a second (a live viewer lags by at most that)."""
        self.stop_event.wait(FLUSH_PERIOD_S)
        with self._lock:
            if self.rr is not None:
                self.rr.flush()

    def _is_due(self, kind: str, rate_hz: float) -> bool:
        return self._sim_time - self._last_logged.get(kind, -1e9) >= 1.0 / rate_hz

    def _due(self, kind: str, rate_hz: float) -> bool:
        if not self._is_due(kind, rate_hz):
            return False
        self._last_logged[kind] = self._sim_time
        return True

    def _on_message(self, envelope: Envelope, message: Message) -> None:
        with self._lock:
            self.log_message(message)

    def log_message(self, message: Message) -> None:
        """Log one message (public so offline tools can replay a capture)."""
        rr_log = self.rr
        if rr_log is None:
            return
        if isinstance(message, RobotState):
            self._sim_time = message.tick * CONTROL_PERIOD_S
            if not self._due("robot", self.config.state_rate_hz):
                return
            rr_log.set_time(self._sim_time)
            rr_log.log_scalar("robot/imu_tilt_deg", tilt_deg(message.imu_orientation))
            rr_log.log_robot(message.base_position, message.base_orientation,
                             message.joint_names, message.joint_positions)
            if self.skeleton is not None and self._due("skeleton", self.config.skeleton_rate_hz):
                rr_log.log_skeleton(self.skeleton.segments(
                    message.base_position, message.base_orientation, message.joint_names,
                    message.joint_positions))
            if message.fallen:
                rr_log.log_text("robot reports a fall", level="ERROR")
            return
        rr_log.set_time(self._sim_time)
        if isinstance(message, GaitState):
            if self._due("gait", self.config.state_rate_hz):
                rr_log.log_gait(message.com, message.zmp, message.left_foot, message.right_foot)
        elif isinstance(message, DepthFrame):
            if self._due("depth", self.config.depth_rate_hz):
                rr_log.log_camera(message.camera_position, message.camera_orientation,
                                  message.fx, message.fy, message.cx, message.cy, message.depth)
        elif isinstance(message, ElevationMap):
            rr_log.log_map(message.to_grid())
        elif isinstance(message, FootstepPlan):
            poses = np.array([[f.x, f.y, f.z, f.yaw] for f in message.footsteps]).reshape(-1, 4)
            rr_log.log_footsteps(poses, [str(f.side) for f in message.footsteps],
                                 [f.swing for f in message.footsteps])
            rr_log.log_text(f"plan {message.plan_id}: {len(message.footsteps)} steps")
        elif isinstance(message, PlannerTree):
            rr_log.log_tree(message.midpoints[:, :3], message.parents)
        elif isinstance(message, PlanAck):
            verdict = "accepted" if message.accepted else f"refused ({message.reason})"
            rr_log.log_text(f"plan {message.plan_id} {verdict}",
                            level="INFO" if message.accepted else "WARN")
        elif isinstance(message, ExecutionStatus):
            key = f"status:{message.state}:{message.step_index}"
            if self._last_logged.get("status_key") != hash(key):
                self._last_logged["status_key"] = hash(key)
                rr_log.log_text(f"execution {message.state} step {message.step_index}/"
                                f"{message.steps_total} {message.detail}".strip())
        elif isinstance(message, Goal | GoalReply):
            rr_log.log_text(str(message))

    def teardown_bus(self) -> None:
        """Flush the recording; stop a served viewer."""
        with self._lock:
            if self.rr is not None:
                self.rr.close()
                self.rr = None
        if self.viewer is not None:
            self.viewer.stop()
