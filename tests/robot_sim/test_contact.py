"""The simulator's contact model: compliant soles, their friction, leg-leg collision, and a
long single support in which the support foot must not spin."""

from __future__ import annotations

import math

import numpy as np
import pybullet as pb
import pytest

from protocol.scenario import parse_scenario
from robot_sim import model
from robot_sim.nao import ANKLE_LINKS, GRAVITY, NaoSim, SimParams
from robot_sim.sole_contact import configure_sole, solid_floor
from robot_sim.world import build_world

J = model.joint_index
SOLE_HALF = (0.075, 0.0375)  # [m] half length and half width of the 15 x 7.5 cm sole
UNIFORM_PRESSURE_RADIUS = 0.0445  # [m] mean distance of the sole patch from its centre
HALF_DIAGONAL = math.hypot(*SOLE_HALF)  # [m]


def _flat():
    return parse_scenario({"name": "t", "robot": {"start": [0.0, 0.0, 0.0]},
                           "goal": {"position": [1.0, 0.0]}, "map": {"source": "ground-truth"}})


def _one_foot_posture(shift: float, lift: float, left_roll: float | None = None) -> np.ndarray:
    """Both legs rolled by ``shift`` [rad] (torso over the right foot, soles flat), the left
    leg folded by ``lift`` [rad] (its foot off the ground)."""
    q = model.STAND_POSTURE.copy()
    for side in "LR":
        q[J(f"{side}HipRoll")] = shift
        q[J(f"{side}AnkleRoll")] = -shift
    q[J("LHipPitch")] -= lift
    q[J("LKneePitch")] += 2.0 * lift
    q[J("LAnklePitch")] -= lift
    if left_roll is not None:
        q[J("LHipRoll")] = left_roll
    return q


def _stand_on_right_foot(sim: NaoSim) -> None:
    """Shift the weight over 1.2 s, then lift the left foot over 0.6 s (motors only)."""
    for i in range(200):
        shift = 0.32 * min(1.0, i / 120)
        lift = 0.3 * min(1.0, max(0.0, (i - 140) / 60))
        sim.step_control(_one_foot_posture(shift, lift))


LUMPED_COMPLIANCE = SimParams().sole_stiffness  # [N/m] the default: ~1 mm under one foot
RUBBER_LAYER = 1.35e7  # [N/m] the rubber layer alone (see robot_sim.nao)


def _stand(params: SimParams):
    sim = NaoSim(_flat(), params)
    for _ in range(100):
        state = sim.step_control(model.STAND_POSTURE)
    return sim, state


def test_compliant_soles_compress_as_springs_and_share_the_load():
    """A compliant sole sinks F / k on all four corners (~0.5 mm under half the weight at
    5.2e4 N/m), and the two feet carry the same load."""
    params = SimParams(sole_stiffness=LUMPED_COMPLIANCE)
    sim, state = _stand(params)
    with sim:
        truth = sim.ground_truth()
        weight = model.TOTAL_MASS * GRAVITY
        for side in ("left", "right"):
            sink = -truth.soles[side].position[2]
            assert sink == pytest.approx(state.foot_force[side] / params.sole_stiffness,
                                         rel=0.2)
            assert 0.2e-3 < sink < 2e-3  # compliant, and "a few mm at most"
            corners = pb.getContactPoints(bodyA=sim.body, bodyB=sim.ground,
                                          linkIndexA=sim.link_index[ANKLE_LINKS[side]],
                                          physicsClientId=sim.client)
            assert len(corners) == 4  # the slab floor keeps every corner in contact
        assert state.foot_force["left"] == pytest.approx(weight / 2, rel=0.03)
        assert state.foot_force["right"] == pytest.approx(weight / 2, rel=0.03)


@pytest.mark.parametrize("stiffness", [RUBBER_LAYER, 0.0])
def test_rubber_and_rigid_soles_barely_sink(stiffness):
    """NAO's rubber layer alone and pybullet's rigid contact: a few micrometres."""
    sim, state = _stand(SimParams(sole_stiffness=stiffness))
    with sim:
        truth = sim.ground_truth()
        assert all(-truth.soles[s].position[2] < 5e-5 for s in ("left", "right"))
        assert sum(state.foot_force.values()) == pytest.approx(model.TOTAL_MASS * GRAVITY,
                                                               rel=0.02)


def _breakaway_torque(params: SimParams, mass: float = model.TOTAL_MASS) -> float:
    """Yaw torque [N m] at which a sole-sized box configured as NAO's soles starts to spin."""
    client = pb.connect(pb.DIRECT)
    try:
        pb.setGravity(0.0, 0.0, -GRAVITY, physicsClientId=client)
        pb.setPhysicsEngineParameter(fixedTimeStep=params.physics_dt, numSubSteps=0,
                                     numSolverIterations=params.solver_iterations,
                                     physicsClientId=client)
        world = build_world(client, _flat(), 1.0)
        solid_floor(client, world)
        shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[*SOLE_HALF, 0.015],
                                        physicsClientId=client)
        box = pb.createMultiBody(mass, shape, -1, [0.0, 0.0, 0.0151], physicsClientId=client)
        configure_sole(client, box, -1, params)
        for _ in range(300):
            pb.stepSimulation(physicsClientId=client)
        for torque in np.arange(0.0, 10.0, 0.05):
            for _ in range(100):
                pb.applyExternalTorque(box, -1, [0.0, 0.0, float(torque)], pb.WORLD_FRAME,
                                       physicsClientId=client)
                pb.stepSimulation(physicsClientId=client)
            if abs(pb.getBaseVelocity(box, physicsClientId=client)[1][2]) > 0.05:
                return float(torque)
        return math.inf
    finally:
        pb.disconnect(client)


def test_torsional_friction_is_that_of_the_sole_corners():
    """A sole resists spinning with mu N r: r between the physical 0.0445 m of a uniformly
    pressed 15 x 7.5 cm patch and the 0.084 m half-diagonal of its corner contacts."""
    params = SimParams()
    normal = model.TOTAL_MASS * GRAVITY
    radius = _breakaway_torque(params) / (params.friction * normal)
    assert UNIFORM_PRESSURE_RADIUS <= radius <= HALF_DIAGONAL + 0.002
    # pybullet's spinningFriction [m] adds spinning * N on top: that is what the 0 avoids
    extra = _breakaway_torque(SimParams(spinning_friction=0.02)) / (params.friction * normal)
    assert extra - radius == pytest.approx(0.02 / params.friction, abs=0.004)


def test_legs_collide_with_each_other():
    """Swinging the free foot into the support leg: with self-collision it stops at the
    other foot (sub-mm penetration); without, it passes 2 cm into it."""
    depth = {}
    for enabled in (True, False):
        with NaoSim(_flat(), SimParams(self_collision=enabled)) as sim:
            _stand_on_right_foot(sim)
            deepest = 0.0
            for i in range(100):
                roll = 0.32 - 0.7 * min(1.0, i / 60)  # left leg swings inward
                state = sim.step_control(_one_foot_posture(0.32, 0.3, left_roll=roll))
                for other in ("r_ankle", "RTibia", "RThigh"):
                    points = pb.getClosestPoints(sim.body, sim.body, 0.05,
                                                 sim.link_index["l_ankle"],
                                                 sim.link_index[other],
                                                 physicsClientId=sim.client)
                    deepest = min([deepest, *(p[8] for p in points)])
            assert not state.fallen
            depth[enabled] = -deepest
    assert depth[True] < 2e-3
    assert depth[False] > 1e-2


def test_no_self_collision_between_other_links_while_standing():
    with NaoSim(_flat()) as sim:
        assert len(sim.self_collision_pairs) == 9  # thigh, shin, foot x the other leg's
        for _ in range(50):
            sim.step_control(model.STAND_POSTURE)
        assert pb.getContactPoints(sim.body, sim.body, physicsClientId=sim.client) == ()


def test_long_single_support_the_support_foot_does_not_spin():
    """4 s on the right foot while the free leg and the arms swing back and forth at 1 Hz
    (their reaction twists the support foot): it stays within 0.1 deg and 0.5 mm."""
    with NaoSim(_flat()) as sim:
        _stand_on_right_foot(sim)
        before = sim.ground_truth().soles["right"]
        for i in range(400):
            # the swing grows over its first period: no velocity step (a jerk, not walking)
            swing = min(1.0, i / 100) * math.sin(2.0 * math.pi * i / 100)
            q = _one_foot_posture(0.32, 0.3)
            q[J("LHipPitch")] += 0.3 * swing
            q[J("LShoulderPitch")] += 0.5 * swing
            q[J("RShoulderPitch")] -= 0.5 * swing
            state = sim.step_control(q)
            assert not pb.getContactPoints(bodyA=sim.body, bodyB=sim.ground,  # in the air
                                           linkIndexA=sim.link_index["l_ankle"],
                                           physicsClientId=sim.client)
        after = sim.ground_truth().soles["right"]
        assert not state.fallen
        assert abs(math.degrees(after.yaw - before.yaw)) < 0.1
        assert np.linalg.norm(after.position[:2] - before.position[:2]) < 5e-4
