"""NAO's soles on the ground: the contact floor and each sole's friction, compliance, damping.

The sole model (contact stiffness, damping, friction) is derived here, in one place:

* Lateral friction: a rubber sole on indoor floors has a Coulomb coefficient of about
  0.8-1.0 (Brandao et al., "Material recognition CNNs and hierarchical planning for
  biped robot locomotion on slippery terrain", Humanoids 2016, arXiv:1706.08685,
  Table I: carpet 0.82, marble 0.83, wood 0.88, ceramic 0.97). Bullet multiplies the
  two bodies' coefficients, so the floor is given 1.0 and the sole carries the pair's
  value.
* Torsional friction: a flat sole of 15 x 7.5 cm under a uniform pressure resists a
  yaw torque of mu * N * r_eff with r_eff the mean distance of the patch from its
  centre, 0.0445 m (0.53 of the 0.0839 m half-diagonal; Coulomb's law integrated over
  the rectangle). pybullet 3.2.7 keeps up to 4 contact points per foot, at the
  corners of the box, and their lateral friction alone already resists with
  r_eff = 0.078 m (measured: tests/robot_sim/test_contact.py); its
  ``spinningFriction`` [m] adds spinning * mu_other * N_point per point on top
  (btManifoldResult::calculateCombinedSpinningFriction). So any spinning friction
  only widens a gap that is already 1.75x the physical value: it is 0.
* Stiffness: NAO's soles are a rubber layer. Rubber of Shore A 60 has a Young's
  modulus of about 3.6 MPa (Gent's relation, in Qi, Joyce & Boyce, "Durometer hardness
  and the stress-strain behavior of elastomeric materials", Rubber Chem. Technol. 76
  (2003) 419). An unconfined pad of area A = 0.15 x 0.075 m and thickness t = 3 mm
  (the layer's thickness is an estimate) has k = E A / t = 1.35e7 N/m: 4 um under all
  of the 5.3 kg, as good as rigid. What is compliant on a real NAO is the rest of the
  load path (the sole plate on its four FSRs, and most of all the geared, position-
  controlled joints), which this contact does not otherwise model. The default,
  ``sole_stiffness = 5.2e4``, lumps about 1 mm of such compliance under the weight on
  one foot into the sole (the upper end of "a few mm at most"). Measured in closed
  loop (robot_sim.gait_trials, issue 9's diagnosis): on the rubber-only 1.35e7 a
  17 cm step chatters after its touch-down (each foot keeps 1-2 of its 4 contact
  points, the feet take the load in turn) and a foot on one point has no torsional
  friction: support feet spun 10-35 deg and 3 of 4 long-step trials fell; with the
  lumped compliance every foot keeps its 4 points, the same trials land within 1.2 cm
  and 0.3 deg, and with the balance feedback (runtime.gait.stabilizer) every flat
  trial and the full-width stairs walk. 1.35e7 stays a setting; 0 = rigid.
* Damping: critical for half the robot's mass on one sole spring (no bounce: rubber
  soles do not rebound, restitution 0): c = 2 sqrt(k m / 2).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import pybullet as pb

from robot_sim import model
from robot_sim.world import World

if TYPE_CHECKING:  # the settings record lives with the simulator that takes it
    from robot_sim.nao import SimParams

FLOOR_SLAB_HALF_SIZE = 50.0  # [m] the contact floor (the world's plane is infinite)
FLOOR_SLAB_HALF_THICKNESS = 0.05  # [m]
SOLE_CONTACT_POINTS = 4  # pybullet keeps up to 4 points per foot-ground contact (box corners)


def critical_sole_damping(stiffness: float, mass: float) -> float:
    """Damping [N s/m] of a sole spring [N/m] carrying half of ``mass`` [kg], critically."""
    return 2.0 * math.sqrt(stiffness * mass / 2.0)


def solid_floor(client: int, world: World) -> int:
    """Take over the world's floor plane with a slab for contacts (same top, z = 0).

    Bullet's plane-box contact adds corner points only while the manifold has fewer
    than 3 (btConvexPlaneCollisionAlgorithm's perturbation threshold): a foot standing
    still on the plane often keeps 3 of its 4 corners, which on a compliant sole is a
    foot a quarter softer than the other (measured: a 57/43 load split standing still).
    Box-box contact clips the whole face and gives all 4 corners every step.
    Returns the slab's body id.
    """
    half = [FLOOR_SLAB_HALF_SIZE, FLOOR_SLAB_HALF_SIZE, FLOOR_SLAB_HALF_THICKNESS]
    shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=client)
    # a body without a visual shape crashes the EGL renderer: a speck far below the floor
    speck = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[0.001] * 3,
                                 visualFramePosition=[0.0, 0.0, -1.0 + half[2]],
                                 physicsClientId=client)
    slab = pb.createMultiBody(0.0, shape, speck, [0.0, 0.0, -half[2]], physicsClientId=client)
    pb.changeDynamics(slab, -1, lateralFriction=1.0, restitution=0.0, physicsClientId=client)
    pb.setCollisionFilterGroupMask(world.floor, -1, 0, 0, physicsClientId=client)
    return slab


def configure_sole(client: int, body: int, link: int, params: SimParams) -> None:
    """Friction, compliance and damping of one sole (derivation: module docstring)."""
    extra = {}
    if params.sole_stiffness > 0.0:
        damping = (critical_sole_damping(params.sole_stiffness, model.TOTAL_MASS)
                   if params.sole_damping < 0.0 else params.sole_damping)
        # pybullet applies stiffness and damping per contact point
        extra = {"contactStiffness": params.sole_stiffness / SOLE_CONTACT_POINTS,
                 "contactDamping": damping / SOLE_CONTACT_POINTS}
    pb.changeDynamics(body, link, lateralFriction=params.friction,
                      spinningFriction=params.spinning_friction, rollingFriction=0.0,
                      restitution=0.0,
                      frictionAnchor=1,  # anchored contacts: no creep when standing
                      physicsClientId=client, **extra)


__all__ = ["FLOOR_SLAB_HALF_SIZE", "FLOOR_SLAB_HALF_THICKNESS", "SOLE_CONTACT_POINTS",
           "configure_sole", "critical_sole_damping", "solid_floor"]
