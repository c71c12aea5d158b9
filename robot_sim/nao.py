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
from dataclasses import dataclass, field, replace

import numpy as np
import pybullet as pb

from protocol.message_base import CONTROL_PERIOD_S
from protocol.scenario import Scenario
from robot_sim import model
from robot_sim.camera import forget_client, prepare_rendering
from robot_sim.ground_truth import FallEvent, GroundTruth, Pose
from robot_sim.sensor_reading import SensorReading
from robot_sim.sensors import SensorModel, SensorParams
from robot_sim.sole_contact import configure_sole, solid_floor
from robot_sim.world import World, build_world, yaw_quaternion
from runtime.angles import rz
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


SELF_COLLISION_LINKS = ("Thigh", "Tibia", "ankle")  # leg links that can touch the other leg


@dataclass
class SimParams:
    """Physics and robot settings of the simulator (thesis/NAO values as defaults)."""

    physics_dt: float = param(0.001, unit="s", gt=0.0, le=0.005,
                              doc="physics step (1 kHz keeps foot contacts stable)")
    control_period: float = param(CONTROL_PERIOD_S, unit="s", gt=0.0,
                                  doc="NAO's 100 Hz joint loop (one RobotState tick)")
    solver_iterations: int = param(50, ge=10, doc="constraint solver iterations per step")
    friction: float = param(
        0.9, gt=0.0,
        doc="Coulomb friction of sole on floor and patches (rubber on indoor floors: "
            "0.82 carpet to 0.97 ceramic, Brandao et al. 2016; see robot_sim.sole_contact)")
    spinning_friction: float = param(
        0.0, ge=0.0, unit="m",
        doc="pybullet spinningFriction of the soles: extra torsional friction per contact "
            "point on top of the corner points' own (already 1.75x a real 15 x 7.5 cm "
            "sole's mu N 0.0445 m), so 0")
    sole_stiffness: float = param(
        5.2e4, ge=0.0, unit="N/m",
        doc="vertical stiffness of a flat sole on the ground (split over its 4 contact "
            "points): 5.2e4 lumps ~1 mm of the leg's compliance (geared position-"
            "controlled joints, sole plate on FSRs) into it; 1.35e7 = the rubber layer "
            "alone (4 um under the whole weight); 0 = rigid (see robot_sim.sole_contact)")
    sole_damping: float = param(
        -1.0, unit="N s/m",
        doc="damping of a flat sole; < 0: critical for half the robot's mass "
            "(2 sqrt(k m / 2))")
    self_collision: bool = param(
        True, doc="collide thighs, shins and feet of one leg with those of the other")
    position_gain: float = param(0.3, gt=0.0, le=1.0,
                                 doc="pybullet motor position gain (servo stiffness)")
    velocity_gain: float = param(1.0, ge=0.0, le=2.0, doc="pybullet motor velocity gain")
    interpolate_targets: bool = param(
        True, doc="ramp each command linearly over its control period (as NAO's DCM does)")
    effort_scale: float = param(
        2.0, gt=0.0, le=4.0,
        doc="motor torque limit as a multiple of the URDF effort (NAO's nominal values). "
            "The leg motors stall at 2.6-3.6x that (RE-Max 24 stall 59.5 mNm x gear 201.3 "
            "or 130.85, ALD-MOTORS in shared/reference/nao-xtion-elevation-mapping-facts.md); "
            "2x is the peak a geared NAO joint gives for the fraction of a second of a step "
            "(at 1x the support hip roll yields in every single support and the torso tilts "
            "4-7 deg: measured, robot_sim.gait_trials)")
    settle_time: float = param(1.0, unit="s", ge=0.0,
                               doc="time the robot holds its stance after spawn")
    spawn_clearance: float = param(0.001, unit="m", ge=0.0,
                                   doc="soles this far above the ground at spawn")
    fall_tilt_deg: float = param(45.0, unit="deg", gt=0.0, doc="torso tilt that is a fall")
    fall_height: float = param(0.18, unit="m", gt=0.0,
                               doc="torso origin this close to the ground is a fall")
    sensors: SensorParams = field(default_factory=SensorParams)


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
        # Bullet multiplies the two bodies' friction coefficients: the floor's 1.0 leaves
        # the sole-floor pair at the sole's value
        self.world: World = build_world(self.client, scenario, 1.0)
        self.ground = solid_floor(self.client, self.world)
        flags = pb.URDF_USE_INERTIA_FROM_FILE
        if p.self_collision:
            flags |= pb.URDF_USE_SELF_COLLISION | pb.URDF_USE_SELF_COLLISION_EXCLUDE_ALL_PARENTS
        self.body = pb.loadURDF(str(model.URDF_PATH), physicsClientId=self.client,
                                flags=flags)
        infos = [pb.getJointInfo(self.body, i, physicsClientId=self.client)
                 for i in range(pb.getNumJoints(self.body, physicsClientId=self.client))]
        self.link_index = {info[12].decode(): info[0] for info in infos}
        self.link_index[model.TORSO_LINK] = -1
        joint_index = {info[1].decode(): info[0] for info in infos}
        self.joint_ids = [joint_index[name] for name in model.JOINT_NAMES]
        self._mimic = [(model.joint_index(slave), model.joint_index(master))
                       for slave, (master, _, _) in model.MIMIC_JOINTS.items()]
        self.self_collision_pairs: set[tuple[int, int]] = set()
        if p.self_collision:
            self._filter_self_collision()
        for side in ("left", "right"):
            configure_sole(self.client, self.body, self.link_index[ANKLE_LINKS[side]], p)
        # a sleeping multibody would look perfectly still and might ignore new targets
        pb.changeDynamics(self.body, -1, activationState=pb.ACTIVATION_STATE_DISABLE_SLEEPING,
                          physicsClientId=self.client)
        dyn = pb.getDynamicsInfo(self.body, -1, physicsClientId=self.client)
        self._base_inertial = (dyn[3], dyn[4])  # torso link frame -> its inertial frame
        self._base_inertial_inverse = pb.invertTransform(*self._base_inertial)
        # (link, mass [kg]) of every link with mass, base (-1) first: the whole-body CoM
        self._link_masses = [
            (link, mass) for link in range(-1, pb.getNumJoints(self.body,
                                                               physicsClientId=self.client))
            if (mass := pb.getDynamicsInfo(self.body, link, physicsClientId=self.client)[0])
            > 0.0]
        self._ticks = 0  # physics steps since spawn
        self._steps_taken = 0  # physics steps ever (spawn included): what a cache is valid for
        self._truth: tuple[int, GroundTruth] | None = None  # (steps taken, ground truth)
        self.fall: FallEvent | None = None
        self._targets = model.STAND_POSTURE.copy()
        # one batched motor call per physics step (pybullet's setJointMotorControlArray) in
        # place of one call per joint: the same targets, torque limits and gains
        self._motor_forces = (model.JOINT_EFFORT_LIMIT * p.effort_scale).tolist()  # [N m]
        self._position_gains = [p.position_gain] * len(self.joint_ids)
        self._velocity_gains = [p.velocity_gain] * len(self.joint_ids)
        self._zero_velocities = [0.0] * len(self.joint_ids)  # [rad/s] target velocity
        self._mimic_slaves = [slave for slave, _ in self._mimic]
        self._sample_links = [self.link_index[name] for name in (
            model.IMU_LINK, ANKLE_LINKS["left"], ANKLE_LINKS["right"])]
        self._mimic_masters = [master for _, master in self._mimic]
        self._last_imu_velocity = np.zeros(3)
        self.sensors = SensorModel(p.sensors, len(model.JOINT_NAMES), p.control_period)
        self._last_q: np.ndarray | None = None
        self._reading: SensorReading | None = None
        self._spawn()

    def _filter_self_collision(self) -> None:
        """Keep only the self-collision pairs that can really touch.

        One leg's thigh, shin and foot against the other leg's: never adjacent links,
        never the arms or the torso.
        """
        shaped = [i for i in range(-1, pb.getNumJoints(self.body, physicsClientId=self.client))
                  if pb.getCollisionShapeData(self.body, i, physicsClientId=self.client)]
        legs = {side: {self.link_index[name] for name in self.link_index
                       if name[0].lower() == side and name.endswith(SELF_COLLISION_LINKS)}
                for side in "lr"}
        self.self_collision_pairs = {(a, b) for a in legs["l"] for b in legs["r"]}
        for k, a in enumerate(shaped):
            for b in shaped[k + 1:]:
                wanted = (a, b) in self.self_collision_pairs or (b, a) in self.self_collision_pairs
                pb.setCollisionFilterPair(self.body, self.body, a, b, int(wanted),
                                          physicsClientId=self.client)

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
        offset = rz(yaw) @ mid
        base = np.array([x, y, ground + self.params.spawn_clearance]) - offset
        self._set_base_link_pose(tuple(base), yaw_quaternion(yaw))
        self._configure_motors(stand)
        self._last_imu_velocity = np.zeros(3)
        settle = round(self.params.settle_time / self.params.control_period)
        for _ in range(settle):
            self.step_control(stand)
        self._ticks = 0  # time starts when the settled robot is handed over
        self._truth = None  # it was read on the old clock
        self.fall = None
        # the inertial unit's yaw is zeroed on the start heading at hand-over
        self.sensors.yaw_error = 0.0
        self._sample(self.params.control_period)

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
        """Targets clipped to the joint limits, with the mimic joint following its master.

        ``targets`` may be one vector or a stack of them (one row per physics step).
        """
        target = np.clip(np.asarray(targets, dtype=np.float64),
                         model.JOINT_LOWER, model.JOINT_UPPER)
        # one HipYawPitch motor drives both joints
        target[..., self._mimic_slaves] = target[..., self._mimic_masters]
        return target

    def _configure_motors(self, targets: np.ndarray) -> None:
        """Command every motor once joint by joint, with its velocity limit.

        ``setJointMotorControlArray`` (the batched call of :meth:`_command`) takes no
        ``maxVelocity``; a pybullet motor keeps the velocity limit it was last given
        (the multibody motor's right-hand-side clamp is set only by a command that
        names one), so it is given here, once, before the first step.
        """
        target = self._limited(targets)
        self._targets = target
        p = self.params
        for i, jid in enumerate(self.joint_ids):
            pb.setJointMotorControl2(
                self.body, jid, pb.POSITION_CONTROL, targetPosition=float(target[i]),
                targetVelocity=0.0, force=self._motor_forces[i],
                maxVelocity=float(model.JOINT_VELOCITY_LIMIT[i]),
                positionGain=p.position_gain, velocityGain=p.velocity_gain,
                physicsClientId=self.client)

    def _command(self, target: np.ndarray) -> None:
        """Send already limited targets [rad] to every motor in one call."""
        self._targets = target
        pb.setJointMotorControlArray(
            self.body, self.joint_ids, pb.POSITION_CONTROL, targetPositions=target.tolist(),
            targetVelocities=self._zero_velocities, forces=self._motor_forces,
            positionGains=self._position_gains, velocityGains=self._velocity_gains,
            physicsClientId=self.client)

    def step_control(self, joint_targets: np.ndarray, period: float | None = None) -> SensorReading:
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
        if self.params.interpolate_targets:
            # NAO's motor boards (the DCM) ramp each 10 ms command over the period; a jump
            # every period would jerk the servos and make the feet chatter. Row k - 1 is
            # step k's target, start + (k / steps) (goal - start), limited as one command.
            fractions = np.arange(1, steps + 1) / steps
            ramp = self._limited(start + fractions[:, None] * (goal - start))
        else:
            ramp = goal[None, :]
        client = self.client
        for k in range(steps):
            if k < len(ramp):
                self._command(ramp[k])
            pb.stepSimulation(physicsClientId=client)
        self._ticks += steps
        self._steps_taken += steps
        self._sample(steps * self.params.physics_dt)
        self._judge_fall()
        return self.read_state()

    # -- the world (never the robot) ----------------------------------------------------

    def place_box(self, index: int, x: float, y: float, yaw: float, terrain: Scenario) -> None:
        """Put box ``index`` of the world at (x, y) [m], heading ``yaw`` [rad] (the world moves).

        The box is static (kinematic): physics pushes the robot out of it if it
        slides into a foot, but nothing pushes the box. ``terrain`` is the world
        as it now stands (the fall check's ground height is read from it).
        """
        patch = terrain.patches[index]
        pb.resetBasePositionAndOrientation(self.world.patches[index],
                                           [x, y, patch.height / 2.0], yaw_quaternion(yaw),
                                           physicsClientId=self.client)
        self.scenario = terrain
        self._truth = None  # the ground below the torso may have changed

    def box_contacts(self, index: int) -> list[str]:
        """The robot's links in contact with box ``index`` (ground truth), by name."""
        names = {link: name for name, link in self.link_index.items()}
        points = pb.getContactPoints(self.body, self.world.patches[index],
                                     physicsClientId=self.client)
        return sorted({names.get(point[3], str(point[3])) for point in points})

    @property
    def joint_targets(self) -> np.ndarray:
        """The last applied targets [rad] (after clipping and the mimic)."""
        return self._targets.copy()

    # -- sensors ------------------------------------------------------------------------

    def read_state(self) -> SensorReading:
        """Joint encoders, IMU and FSRs, as NAO's drivers report them.

        One sample per control period (the last one taken): reading twice gives the
        same values, as a driver's buffer would.
        """
        assert self._reading is not None
        return replace(self._reading, fallen=self.fall is not None)

    def _sample(self, dt: float) -> None:
        """Take the drivers' sample at the end of a period of ``dt`` [s] (truth -> errors)."""
        states = pb.getJointStates(self.body, self.joint_ids, physicsClientId=self.client)
        q = self.sensors.encoders(np.array([s[0] for s in states]))
        dq = np.zeros_like(q) if self._last_q is None else (q - self._last_q) / dt
        self._last_q = q
        # the IMU (with its velocity) and both ankles (for the FSRs) in one query
        imu, *ankles = pb.getLinkStates(
            self.body, self._sample_links, computeLinkVelocity=1, computeForwardKinematics=1,
            physicsClientId=self.client)
        rot = _rotation(imu[5])
        velocity = np.array(imu[6])
        accel_world = (velocity - self._last_imu_velocity) / dt
        self._last_imu_velocity = velocity
        specific_force = rot.T @ (accel_world + np.array([0.0, 0.0, GRAVITY]))
        reading = self.sensors.imu(rot, rot.T @ np.array(imu[7]), specific_force)
        left, right = (Pose(np.array(state[4]), _rotation(state[5])) for state in ankles)
        self._reading = SensorReading(
            t=self.t, q=q, dq=dq, imu_quaternion=reading.quaternion, gyro=reading.gyro,
            accelerometer=reading.accelerometer,
            fsr_left=self.sensors.fsr("left", self._fsr_truth("left", left)),
            fsr_right=self.sensors.fsr("right", self._fsr_truth("right", right)))

    def _imu_velocity(self) -> np.ndarray:
        imu = pb.getLinkState(self.body, self.link_index[model.IMU_LINK],
                              computeLinkVelocity=1, physicsClientId=self.client)
        return np.array(imu[6])

    def _fsr_truth(self, side: str, ankle: Pose | None = None) -> np.ndarray:
        """Split each foot contact's normal force over the 4 FSRs (bilinear weights).

        ``ankle``: the ankle's pose now, if the caller has it (else it is looked up).
        """
        link = self.link_index[ANKLE_LINKS[side]]
        contacts = pb.getContactPoints(bodyA=self.body, linkIndexA=link,
                                       physicsClientId=self.client)
        out = np.zeros(4)
        if not contacts:
            return out
        if ankle is None:
            ankle = self._link_pose(ANKLE_LINKS[side])
        fsr = FSR_POSITIONS[side]
        x_front, x_rear = fsr[0, 0], fsr[2, 0]
        y_left, y_right = fsr[0, 1], fsr[1, 1]
        rotation_t, origin = ankle.rotation.T, ankle.position
        for contact in contacts:
            force = contact[9]
            local = rotation_t @ (np.array(contact[5]) - origin)
            # plain floats: min/max give np.clip's value without its call overhead
            u = min(max((float(local[0]) - x_rear) / (x_front - x_rear), 0.0), 1.0)
            v = min(max((float(local[1]) - y_right) / (y_left - y_right), 0.0), 1.0)
            out += force * np.array([u * v, u * (1 - v), (1 - u) * v, (1 - u) * (1 - v)])
        return out

    # -- ground truth (tests and the fall judge only) ----------------------------------

    def _link_pose(self, name: str) -> Pose:
        index = self.link_index[name]
        if index == -1:
            com_pos, com_quat = pb.getBasePositionAndOrientation(self.body,
                                                                 physicsClientId=self.client)
            pos, quat = pb.multiplyTransforms(com_pos, com_quat, *self._base_inertial_inverse)
        else:
            state = pb.getLinkState(self.body, index, computeForwardKinematics=1,
                                    physicsClientId=self.client)
            pos, quat = state[4], state[5]
        return Pose(np.array(pos), _rotation(quat))

    def _link_poses(self, names: tuple[str, ...]) -> list[Pose]:
        """Poses of several (non-base) links in one query (one forward kinematics)."""
        states = pb.getLinkStates(self.body, [self.link_index[name] for name in names],
                                  computeForwardKinematics=1, physicsClientId=self.client)
        return [Pose(np.array(state[4]), _rotation(state[5])) for state in states]

    def ground_truth(self) -> GroundTruth:
        """Simulator ground truth. FOR TESTS ONLY: no controller may read it.

        Computed once per physics state: asking again before the next step (the fall
        check, the referee, the camera all do) returns the same object.
        """
        if self._truth is not None and self._truth[0] == self._steps_taken:
            return self._truth[1]
        torso = self._link_pose(model.TORSO_LINK)
        left, right, camera = self._link_poses(
            (model.SOLE_LINKS["left"], model.SOLE_LINKS["right"], model.CAMERA_LINK))
        tilt = math.degrees(math.acos(float(np.clip(torso.rotation[2, 2], -1.0, 1.0))))
        ground = float(self.scenario.ground_height(torso.position[0], torso.position[1]))
        truth = GroundTruth(t=self.t, torso=torso, soles={"left": left, "right": right},
                            camera=camera, com=self._com(), torso_tilt_deg=tilt,
                            torso_height=float(torso.position[2] - ground))
        self._truth = (self._steps_taken, truth)
        return truth

    def _com(self) -> np.ndarray:
        base = pb.getBasePositionAndOrientation(self.body, physicsClientId=self.client)[0]
        links = iter(pb.getLinkStates(self.body, [k for k, _ in self._link_masses if k >= 0],
                                      physicsClientId=self.client))
        total = x = y = z = 0.0  # plain floats: numpy's arithmetic, without its overhead
        for link, mass in self._link_masses:
            px, py, pz = base if link == -1 else next(links)[0]
            total += mass
            x, y, z = x + mass * px, y + mass * py, z + mass * pz
        return np.array([x, y, z]) / total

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
