"""A simulated NAO v5 standing in a World of Stairs (pybullet, in process).

This is the API both the gait helper's closed loop and the sim daemon use::

    sim = NaoSim(load_scenario("config/scenarios/simple-staircase-2cm.toml"))
    state = sim.read_state()                  # what NAO's drivers give
    state = sim.step_control(targets)         # one 10 ms control period
    truth = sim.ground_truth()                # tests only: base and sole poses

The robot moves only through its joint motors (position control with NAO's
velocity and effort limits) against gravity and contacts. The base and joint
state are set exactly once, at spawn, after which the robot settles under its
own motors. ``read_state`` gives only what a real NAO measures: joint encoder
angles and velocities, the torso IMU and the foot force sensors (FSRs).
Ground truth lives behind :meth:`NaoSim.ground_truth`, for tests and the fall
judge; controllers must not read it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pybullet as pb

from protocol.scenario import Scenario
from robot_sim import model
from robot_sim.camera import forget_client, prepare_rendering
from robot_sim.world import World, build_world, yaw_quaternion
from runtime.config import param

GRAVITY = 9.81  # [m/s^2]

# FSR positions (x, y) in the ankle frame [m], order FL, FR, RL, RR (reference A5)
FSR_POSITIONS = {
    "left": np.array([[0.07025, 0.0299], [0.07025, -0.0231],
                      [-0.03025, 0.0299], [-0.02965, -0.0191]]),
    "right": np.array([[0.07025, 0.0231], [0.07025, -0.0299],
                       [-0.03025, 0.0191], [-0.02965, -0.0299]]),
}
ANKLE_LINKS = {"left": "l_ankle", "right": "r_ankle"}


@dataclass
class SimParams:
    """Physics and robot settings of the simulator (thesis/NAO values as defaults)."""

    physics_dt: float = param(0.001, unit="s", gt=0.0, le=0.005,
                              doc="physics step (1 kHz keeps foot contacts stable)")
    control_period: float = param(0.01, unit="s", gt=0.0, doc="NAO's 100 Hz joint loop")
    solver_iterations: int = param(50, ge=10, doc="constraint solver iterations per step")
    friction: float = param(1.0, gt=0.0, doc="lateral friction of feet, floor and patches")
    spinning_friction: float = param(0.005, ge=0.0, unit="m",
                                     doc="torsional friction of the feet")
    position_gain: float = param(0.3, gt=0.0, le=1.0,
                                 doc="pybullet motor position gain (servo stiffness)")
    velocity_gain: float = param(1.0, ge=0.0, le=2.0, doc="pybullet motor velocity gain")
    interpolate_targets: bool = param(
        True, doc="ramp each command linearly over its control period (as NAO's DCM does)")
    effort_scale: float = param(
        1.0, gt=0.0, le=4.0,
        doc="motor torque limit as a multiple of the URDF effort (NAO's documented values; "
            "leg motors stall at 2.6-3.6x that: motor stall torque x gear ratio, reference A2)")
    settle_time: float = param(1.0, unit="s", ge=0.0,
                               doc="time the robot holds its stance after spawn")
    spawn_clearance: float = param(0.001, unit="m", ge=0.0,
                                   doc="soles this far above the ground at spawn")
    fall_tilt_deg: float = param(45.0, unit="deg", gt=0.0, doc="torso tilt that is a fall")
    fall_height: float = param(0.18, unit="m", gt=0.0,
                               doc="torso origin this close to the ground is a fall")


@dataclass(frozen=True)
class RobotState:
    """What NAO's drivers report at one instant (no ground truth here).

    Attributes:
        t: Simulated time [s] since spawn.
        q: Joint encoder angles [rad], ``model.JOINT_NAMES`` order.
        dq: Joint velocities [rad/s].
        imu_quaternion: Torso orientation in the world (x, y, z, w), as NAO's
            inertial unit estimates it (gravity-aligned; its yaw is not to be
            trusted on a real robot).
        gyro: Angular velocity in the IMU frame [rad/s].
        accelerometer: Specific force in the IMU frame [m/s^2] (+9.81 on z at rest).
        fsr_left: Four FSR forces of the left foot [N] (FL, FR, RL, RR).
        fsr_right: Same for the right foot.
        fallen: Whether the simulator has declared a fall.
    """

    t: float
    q: np.ndarray
    dq: np.ndarray
    imu_quaternion: np.ndarray
    gyro: np.ndarray
    accelerometer: np.ndarray
    fsr_left: np.ndarray
    fsr_right: np.ndarray
    fallen: bool = False

    @property
    def foot_force(self) -> dict[str, float]:
        """Total normal force per foot [N] (sum of its FSRs)."""
        return {"left": float(self.fsr_left.sum()), "right": float(self.fsr_right.sum())}


@dataclass(frozen=True)
class Pose:
    """A rigid pose in the world: position [m] and rotation matrix."""

    position: np.ndarray
    rotation: np.ndarray

    @property
    def yaw(self) -> float:
        """Heading of the x axis about world z [rad]."""
        return math.atan2(self.rotation[1, 0], self.rotation[0, 0])

    def xyz_yaw(self) -> np.ndarray:
        """(x, y, z, yaw) as footsteps are written."""
        return np.array([*self.position, self.yaw])


@dataclass(frozen=True)
class GroundTruth:
    """Simulator ground truth, FOR TESTS AND THE FALL JUDGE ONLY (not a sensor)."""

    t: float
    torso: Pose
    soles: dict[str, Pose]
    camera: Pose  # Xtion optical frame (z along the view, x right, y down)
    com: np.ndarray  # [m] whole-body centre of mass
    torso_tilt_deg: float  # angle between the torso z axis and world z
    torso_height: float  # [m] torso origin above the ground below it


@dataclass(frozen=True)
class FallEvent:
    """The moment the simulator declared a fall."""

    t: float
    reason: str
    torso_tilt_deg: float
    torso_height: float


def _rotation(quat: tuple[float, ...] | np.ndarray) -> np.ndarray:
    return np.array(pb.getMatrixFromQuaternion(list(quat))).reshape(3, 3)


class NaoSim:
    """A NAO spawned standing at a scenario's start, stepped one control period at a time."""

    def __init__(self, scenario: Scenario, params: SimParams | None = None, *,
                 gui: bool = False, rendering: bool = False) -> None:
        """Connect pybullet, build the scenario's world, spawn and settle the robot.

        Args:
            scenario: The world and the start stance.
            params: Physics and robot settings.
            gui: Open pybullet's GUI window (needs a display).
            rendering: Load the EGL renderer plugin (it must load before the world
                is built) so that ``XtionCamera.capture`` on ``self.client`` uses
                EGL; without it captures use the tiny renderer (faster at QVGA).
        """
        self.scenario = scenario
        self.params = params or SimParams()
        self.client = pb.connect(pb.GUI if gui else pb.DIRECT)
        if rendering and not gui:
            prepare_rendering(self.client)
        p = self.params
        pb.setGravity(0.0, 0.0, -GRAVITY, physicsClientId=self.client)
        pb.setPhysicsEngineParameter(fixedTimeStep=p.physics_dt, numSubSteps=0,
                                     numSolverIterations=p.solver_iterations,
                                     physicsClientId=self.client)
        self.world: World = build_world(self.client, scenario, p.friction)
        self.body = pb.loadURDF(str(model.URDF_PATH), physicsClientId=self.client,
                                flags=pb.URDF_USE_INERTIA_FROM_FILE)
        infos = [pb.getJointInfo(self.body, i, physicsClientId=self.client)
                 for i in range(pb.getNumJoints(self.body, physicsClientId=self.client))]
        self.link_index = {info[12].decode(): info[0] for info in infos}
        self.link_index[model.TORSO_LINK] = -1
        joint_index = {info[1].decode(): info[0] for info in infos}
        self.joint_ids = [joint_index[name] for name in model.JOINT_NAMES]
        self._mimic = [(model.joint_index(slave), model.joint_index(master))
                       for slave, (master, _, _) in model.MIMIC_JOINTS.items()]
        for side in ("left", "right"):
            pb.changeDynamics(self.body, self.link_index[ANKLE_LINKS[side]],
                              lateralFriction=p.friction, spinningFriction=p.spinning_friction,
                              rollingFriction=0.0, restitution=0.0,
                              frictionAnchor=1,  # anchored contacts: no creep when standing
                              physicsClientId=self.client)
        # a sleeping multibody would look perfectly still and might ignore new targets
        pb.changeDynamics(self.body, -1, activationState=pb.ACTIVATION_STATE_DISABLE_SLEEPING,
                          physicsClientId=self.client)
        dyn = pb.getDynamicsInfo(self.body, -1, physicsClientId=self.client)
        self._base_inertial = (dyn[3], dyn[4])  # torso link frame -> its inertial frame
        self._ticks = 0  # physics steps since spawn
        self.fall: FallEvent | None = None
        self._targets = model.STAND_POSTURE.copy()
        self._last_imu_velocity = np.zeros(3)
        self._accelerometer = np.zeros(3)
        self._spawn()

    # -- spawn (the only place where state is set) --------------------------------------

    def _spawn(self) -> None:
        x, y, yaw = self.scenario.start
        stand = model.STAND_POSTURE
        ident = (0.0, 0.0, 0.0, 1.0)
        self._set_base_link_pose((0.0, 0.0, 0.0), ident)
        for jid, value in zip(self.joint_ids, stand, strict=True):
            pb.resetJointState(self.body, jid, float(value), 0.0, physicsClientId=self.client)
        soles = [self._link_pose(model.SOLE_LINKS[s]).position for s in ("left", "right")]
        mid = (soles[0] + soles[1]) / 2.0  # feet midpoint in the torso frame
        ground = float(self.scenario.ground_height(x, y))
        c, s = math.cos(yaw), math.sin(yaw)
        offset = np.array([c * mid[0] - s * mid[1], s * mid[0] + c * mid[1], mid[2]])
        base = np.array([x, y, ground + self.params.spawn_clearance]) - offset
        self._set_base_link_pose(tuple(base), yaw_quaternion(yaw))
        self._command(stand)
        self._last_imu_velocity = np.zeros(3)
        settle = round(self.params.settle_time / self.params.control_period)
        for _ in range(settle):
            self.step_control(stand)
        self._ticks = 0  # time starts when the settled robot is handed over
        self.fall = None

    def _set_base_link_pose(self, pos: tuple[float, ...], quat: tuple[float, ...]) -> None:
        com_pos, com_quat = pb.multiplyTransforms(pos, quat, *self._base_inertial)
        pb.resetBasePositionAndOrientation(self.body, com_pos, com_quat,
                                           physicsClientId=self.client)
        pb.resetBaseVelocity(self.body, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)

    # -- control ------------------------------------------------------------------------

    @property
    def t(self) -> float:
        """Simulated time since the settled robot was handed over [s]."""
        return self._ticks * self.params.physics_dt

    def _limited(self, targets: np.ndarray) -> np.ndarray:
        """Targets clipped to the joint limits, with the mimic joint following its master."""
        target = np.clip(np.asarray(targets, dtype=np.float64),
                         model.JOINT_LOWER, model.JOINT_UPPER)
        for slave, master in self._mimic:
            target[slave] = target[master]  # one HipYawPitch motor drives both joints
        return target

    def _command(self, targets: np.ndarray) -> None:
        target = self._limited(targets)
        self._targets = target
        p = self.params
        for i, jid in enumerate(self.joint_ids):
            pb.setJointMotorControl2(
                self.body, jid, pb.POSITION_CONTROL, targetPosition=float(target[i]),
                targetVelocity=0.0, force=float(model.JOINT_EFFORT_LIMIT[i] * p.effort_scale),
                maxVelocity=float(model.JOINT_VELOCITY_LIMIT[i]),
                positionGain=p.position_gain, velocityGain=p.velocity_gain,
                physicsClientId=self.client)

    def step_control(self, joint_targets: np.ndarray, period: float | None = None) -> RobotState:
        """Apply joint position targets and advance one control period.

        Args:
            joint_targets: Target angles [rad] in ``model.JOINT_NAMES`` order
                (clipped to the joint limits; RHipYawPitch follows LHipYawPitch).
                With ``params.interpolate_targets`` the motors' targets ramp
                linearly from the previous command to this one over the period.
            period: Control period [s]; default ``params.control_period``.

        Returns:
            The robot state at the end of the period. After a fall the
            simulator stops stepping: the call returns the state at the fall.
        """
        targets = np.asarray(joint_targets, dtype=np.float64)
        if targets.shape != (len(model.JOINT_NAMES),) or not np.all(np.isfinite(targets)):
            raise ValueError(f"joint_targets must be {len(model.JOINT_NAMES)} finite angles")
        if self.fall is not None:
            return self.read_state()
        period = self.params.control_period if period is None else period
        steps = max(1, round(period / self.params.physics_dt))
        start = self._targets.copy()
        goal = self._limited(targets)
        for k in range(1, steps + 1):
            if self.params.interpolate_targets:
                # NAO's motor boards (the DCM) ramp each 10 ms command over the period;
                # a jump every period would jerk the servos and make the feet chatter
                self._command(start + (k / steps) * (goal - start))
            elif k == 1:
                self._command(goal)
            pb.stepSimulation(physicsClientId=self.client)
            self._ticks += 1
        velocity = self._imu_velocity()
        dt = steps * self.params.physics_dt
        accel_world = (velocity - self._last_imu_velocity) / dt
        self._last_imu_velocity = velocity
        rot = self._link_pose(model.IMU_LINK).rotation
        self._accelerometer = rot.T @ (accel_world + np.array([0.0, 0.0, GRAVITY]))
        self._judge_fall()
        return self.read_state()

    @property
    def joint_targets(self) -> np.ndarray:
        """The last applied targets [rad] (after clipping and the mimic)."""
        return self._targets.copy()

    # -- sensors ------------------------------------------------------------------------

    def read_state(self) -> RobotState:
        """Joint encoders, IMU and FSRs, as NAO's drivers report them."""
        states = pb.getJointStates(self.body, self.joint_ids, physicsClientId=self.client)
        q = np.array([s[0] for s in states])
        dq = np.array([s[1] for s in states])
        imu = pb.getLinkState(self.body, self.link_index[model.IMU_LINK],
                              computeLinkVelocity=1, computeForwardKinematics=1,
                              physicsClientId=self.client)
        rot = _rotation(imu[5])
        gyro = rot.T @ np.array(imu[7])
        return RobotState(t=self.t, q=q, dq=dq, imu_quaternion=np.array(imu[5]), gyro=gyro,
                          accelerometer=self._accelerometer.copy(),
                          fsr_left=self._fsr("left"), fsr_right=self._fsr("right"),
                          fallen=self.fall is not None)

    def _imu_velocity(self) -> np.ndarray:
        imu = pb.getLinkState(self.body, self.link_index[model.IMU_LINK],
                              computeLinkVelocity=1, physicsClientId=self.client)
        return np.array(imu[6])

    def _fsr(self, side: str) -> np.ndarray:
        """Split each foot contact's normal force over the 4 FSRs (bilinear weights)."""
        link = self.link_index[ANKLE_LINKS[side]]
        contacts = pb.getContactPoints(bodyA=self.body, linkIndexA=link,
                                       physicsClientId=self.client)
        out = np.zeros(4)
        if not contacts:
            return out
        ankle = self._link_pose(ANKLE_LINKS[side])
        fsr = FSR_POSITIONS[side]
        x_front, x_rear = fsr[0, 0], fsr[2, 0]
        y_left, y_right = fsr[0, 1], fsr[1, 1]
        for contact in contacts:
            force = contact[9]
            local = ankle.rotation.T @ (np.array(contact[5]) - ankle.position)
            u = float(np.clip((local[0] - x_rear) / (x_front - x_rear), 0.0, 1.0))
            v = float(np.clip((local[1] - y_right) / (y_left - y_right), 0.0, 1.0))
            out += force * np.array([u * v, u * (1 - v), (1 - u) * v, (1 - u) * (1 - v)])
        return out

    # -- ground truth (tests and the fall judge only) ----------------------------------

    def _link_pose(self, name: str) -> Pose:
        index = self.link_index[name]
        if index == -1:
            com_pos, com_quat = pb.getBasePositionAndOrientation(self.body,
                                                                 physicsClientId=self.client)
            inv = pb.invertTransform(*self._base_inertial)
            pos, quat = pb.multiplyTransforms(com_pos, com_quat, *inv)
        else:
            state = pb.getLinkState(self.body, index, computeForwardKinematics=1,
                                    physicsClientId=self.client)
            pos, quat = state[4], state[5]
        return Pose(np.array(pos), _rotation(quat))

    def ground_truth(self) -> GroundTruth:
        """Simulator ground truth. FOR TESTS ONLY: no controller may read it."""
        torso = self._link_pose(model.TORSO_LINK)
        soles = {side: self._link_pose(name) for side, name in model.SOLE_LINKS.items()}
        tilt = math.degrees(math.acos(float(np.clip(torso.rotation[2, 2], -1.0, 1.0))))
        ground = float(self.scenario.ground_height(torso.position[0], torso.position[1]))
        camera = self._link_pose(model.CAMERA_LINK)
        return GroundTruth(t=self.t, torso=torso, soles=soles, camera=camera, com=self._com(),
                           torso_tilt_deg=tilt, torso_height=float(torso.position[2] - ground))

    def _com(self) -> np.ndarray:
        total, acc = 0.0, np.zeros(3)
        n = pb.getNumJoints(self.body, physicsClientId=self.client)
        for link in range(-1, n):
            mass = pb.getDynamicsInfo(self.body, link, physicsClientId=self.client)[0]
            if mass <= 0.0:
                continue
            if link == -1:
                pos = pb.getBasePositionAndOrientation(self.body, physicsClientId=self.client)[0]
            else:
                pos = pb.getLinkState(self.body, link, physicsClientId=self.client)[0]
            total += mass
            acc += mass * np.array(pos)
        return acc / total

    def _judge_fall(self) -> None:
        if self.fall is not None:
            return
        truth = self.ground_truth()
        reason = ""
        if truth.torso_tilt_deg > self.params.fall_tilt_deg:
            reason = f"torso tilt {truth.torso_tilt_deg:.1f} deg > {self.params.fall_tilt_deg}"
        elif truth.torso_height < self.params.fall_height:
            reason = f"torso {truth.torso_height:.3f} m above ground < {self.params.fall_height}"
        if reason:
            self.fall = FallEvent(t=self.t, reason=reason, torso_tilt_deg=truth.torso_tilt_deg,
                                  torso_height=truth.torso_height)

    # -- lifetime -----------------------------------------------------------------------

    def close(self) -> None:
        """Disconnect the pybullet client."""
        if self.client >= 0:
            pb.disconnect(physicsClientId=self.client)
            forget_client(self.client)
            self.client = -1

    def __enter__(self) -> NaoSim:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
