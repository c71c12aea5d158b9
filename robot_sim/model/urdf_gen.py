"""Write the NAO v5 (H25) URDF from the published numbers.

Run ``python -m robot_sim.model.urdf_gen [--out config/robots/nao_v5.urdf]``.

Every number below comes from ``shared/reference/nao-xtion-elevation-mapping-facts.md``
(sections A1-A5: ros-naoqi V50 URDF, Aldebaran link docs, B-Human). Choices made here:

* Hands (``LHand``/``RHand``) are left out: they carry no mass of their own in
  the model (the wrist link's mass includes the hand) and walking never uses
  them. The model has 24 revolute joints; ``RHipYawPitch`` mimics
  ``LHipYawPitch`` (one motor), so 23 degrees of freedom.
* Foot height: 45.19 mm (Aldebaran V3.3+ docs, NaoTH, B-Human), not the
  ros-naoqi URDF's 45.11 mm (the V3.2 value).
* Sole: the B-Human SimRobot foot box, 150 x 75 x 30 mm, centre x +20 mm and
  y +/-3 mm outward from the ankle; its bottom face is the sole plane. The
  fixed links ``l_sole``/``r_sole`` sit at the centre of that bottom face.
* Only the diagonal of each inertia is published; products are zero.
* Collision shapes are primitives (box, sphere, cylinder); no meshes.
* IMU: link ``imu`` at the accelerometer position in the torso.
* Xtion: link ``xtion`` on top of the head (the thesis mounts the ASUS Xtion
  Pro on NAO's head), massless so the model keeps its 5.305 kg. Its optical
  frame ``xtion_optical`` (z along the view, x right, y down) is pitched down
  by ``XTION_PITCH`` so that, standing with the head level, the floor from
  about 0.2 m to 1.1 m ahead is in view (every point farther than the
  sensor's 0.5 m minimum range).
"""

from __future__ import annotations

import argparse
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

FOOT_HEIGHT = 0.04519  # [m] ankle roll axis -> sole plane (doc value)
SOLE_SIZE = (0.150, 0.075, 0.030)  # [m] foot box x, y, z (B-Human SimRobot)
SOLE_OFFSET_X = 0.020  # [m] box centre ahead of the ankle
SOLE_OFFSET_Y = 0.003  # [m] box centre outward (+y left foot, -y right foot)
HEAD_TOP_Z = 0.1099  # [m] top of head above HeadPitch (HeadTouchMiddle sensor)
XTION_SIZE = (0.035, 0.180, 0.050)  # [m] Xtion body depth, width, height
XTION_PITCH = math.radians(50.0)  # [rad] optical axis below horizontal, head level
XTION_OFFSET = (0.0, 0.0, HEAD_TOP_Z + XTION_SIZE[2] / 2.0)  # [m] in the Head frame
IMU_OFFSET = (-0.008, 0.00606, 0.027)  # [m] accelerometer in the torso frame

DEFAULT_OUT = Path(__file__).resolve().parents[2] / "config" / "robots" / "nao_v5.urdf"


@dataclass(frozen=True)
class Inertial:
    """Mass [kg], centre of mass [m] and diagonal inertia [kg m^2] in the link frame."""

    mass: float
    com: tuple[float, float, float]
    diag: tuple[float, float, float]


@dataclass(frozen=True)
class Shape:
    """A primitive collision shape in the link frame."""

    kind: str  # "box" | "sphere" | "cylinder"
    dims: tuple[float, ...]  # box (x, y, z) | sphere (r,) | cylinder (r, length) [m]
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Joint:
    """A joint and the link it moves (revolute unless limits are None -> fixed)."""

    name: str
    parent: str
    child: str
    xyz: tuple[float, float, float]
    axis: tuple[float, float, float] = (0.0, 0.0, 0.0)
    lower: float = 0.0  # [rad]
    upper: float = 0.0  # [rad]
    velocity: float = 0.0  # [rad/s]
    effort: float = 0.0  # [N m]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    fixed: bool = False
    mimic: str = ""
    inertial: Inertial | None = None
    shapes: tuple[Shape, ...] = field(default_factory=tuple)


TORSO = Inertial(1.04956, (-0.00413, 0.0, 0.04342), (0.00308361, 0.0028835, 0.0015924))
TORSO_SHAPES = (Shape("box", (0.090, 0.130, 0.170), (-0.010, 0.0, 0.030)),)

_Y_ROT = (0.0, math.pi / 2.0, 0.0)  # cylinder along x


def _arm(side: str) -> list[Joint]:
    s = 1.0 if side == "L" else -1.0
    low = "l" if side == "L" else "r"
    roll_lo, roll_hi = (-0.314159, 1.32645) if side == "L" else (-1.32645, 0.314159)
    elb_lo, elb_hi = (-1.54462, -0.0349066) if side == "L" else (0.0349066, 1.54462)
    if side == "L":
        bicep = Inertial(0.15777, (0.02455, 0.00563, 0.0033),
                         (8.7181e-05, 0.000274712, 0.000241812))
        forearm = Inertial(0.07761, (0.02556, 0.00281, 0.00076),
                           (2.46746e-05, 3.83837e-05, 3.59708e-05))
    else:
        bicep = Inertial(0.15777, (0.02455, -0.00563, 0.0033),
                         (0.000103401, 0.00027077, 0.000254529))
        forearm = Inertial(0.07761, (0.02556, -0.00281, 0.00076),
                           (2.47331e-05, 3.84719e-05, 3.59319e-05))
    return [
        Joint(f"{side}ShoulderPitch", "torso", f"{side}Shoulder", (0.0, s * 0.098, 0.1),
              (0, 1, 0), -2.08567, 2.08567, 8.26797, 1.329,
              inertial=Inertial(0.09304, (-0.00165, -s * 0.02663, 0.00014),
                                (1.83025e-05, 1.39005e-05, 2.01862e-05))),
        Joint(f"{side}ShoulderRoll", f"{side}Shoulder", f"{side}Bicep", (0.0, 0.0, 0.0),
              (0, 0, 1), roll_lo, roll_hi, 7.19407, 1.7835 if side == "L" else 1.783,
              inertial=bicep,
              shapes=(Shape("cylinder", (0.025, 0.070), (0.055, s * 0.008, 0.0), _Y_ROT),)),
        Joint(f"{side}ElbowYaw", f"{side}Bicep", f"{side}Elbow", (0.105, s * 0.015, 0.0),
              (1, 0, 0), -2.08567, 2.08567, 8.26797, 1.547,
              inertial=Inertial(0.06483, (-0.02744, 0.0, -0.00014),
                                (5.59588e-06, 2.66179e-05, 2.76294e-05))),
        Joint(f"{side}ElbowRoll", f"{side}Elbow", f"{side}ForeArm", (0.0, 0.0, 0.0),
              (0, 0, 1), elb_lo, elb_hi, 7.19407, 1.532, inertial=forearm,
              shapes=(Shape("cylinder", (0.022, 0.045), (0.030, 0.0, 0.0), _Y_ROT),)),
        Joint(f"{side}WristYaw", f"{side}ForeArm", f"{low}_wrist", (0.05595, 0.0, 0.0),
              (1, 0, 0), -1.82387, 1.82387, 24.6229, 0.4075,
              inertial=Inertial(0.18533, (0.03434, -s * 0.00088, 0.00308),
                                (6.86477e-05, 0.000135756, 0.000133228)),
              shapes=(Shape("box", (0.070, 0.040, 0.045), (0.040, 0.0, 0.0)),)),
    ]


def _leg(side: str) -> list[Joint]:
    s = 1.0 if side == "L" else -1.0
    low = "l" if side == "L" else "r"
    hip_roll = (-0.379435, 0.79046) if side == "L" else (-0.79046, 0.379435)
    ankle_pitch = (-1.18944, 0.922581) if side == "L" else (-1.1863, 0.932006)
    ankle_roll = (-0.397761, 0.768992) if side == "L" else (-0.768992, 0.397761)
    pitch_effort = 3.023 if side == "L" else 3.0226
    if side == "L":
        inert = {
            "pelvis": Inertial(0.06981, (-0.00781, -0.01114, 0.02661),
                               (2.3407e-05, 4.76355e-05, 4.97021e-05)),
            "hip": Inertial(0.14053, (-0.01549, 0.00029, -0.00515),
                            (2.38445e-05, 6.08246e-05, 5.43691e-05)),
            "thigh": Inertial(0.38968, (0.00138, 0.00221, -0.05373),
                              (0.000509844, 0.000465358, 0.000301098)),
            "tibia": Inertial(0.30142, (0.00453, 0.00225, -0.04936),
                              (0.000446171, 0.000388084, 0.000185516)),
            "ankle": Inertial(0.13416, (0.00045, 0.00029, 0.00685),
                              (3.22034e-05, 6.7943e-05, 5.48269e-05)),
            "foot": Inertial(0.17184, (0.02542, 0.0033, -0.03239),
                             (8.72911e-05, 0.000353024, 0.000412846)),
        }
    else:
        inert = {
            "pelvis": Inertial(0.06981, (-0.00781, 0.01114, 0.02661),
                               (3.18766e-05, 5.18361e-05, 5.39657e-05)),
            "hip": Inertial(0.14053, (-0.01549, -0.00029, -0.00515),
                            (2.38475e-05, 6.0824e-05, 5.43727e-05)),
            "thigh": Inertial(0.38968, (0.00138, -0.00221, -0.05373),
                              (0.000510607, 0.0004665, 0.000301333)),
            "tibia": Inertial(0.30142, (0.00453, -0.00225, -0.04936),
                              (0.000446921, 0.000387711, 0.000183741)),
            "ankle": Inertial(0.13416, (0.00045, -0.00029, 0.00685),
                              (3.22017e-05, 6.79885e-05, 5.48747e-05)),
            "foot": Inertial(0.17184, (0.02542, -0.0033, -0.03239),
                             (8.71513e-05, 0.000352156, 0.000412125)),
        }
    r = math.sqrt(0.5)
    hyp_axis = (0.0, r, -r) if side == "L" else (0.0, r, r)
    sole_z = -FOOT_HEIGHT
    box_center = (SOLE_OFFSET_X, s * SOLE_OFFSET_Y, sole_z + SOLE_SIZE[2] / 2.0)
    return [
        Joint(f"{side}HipYawPitch", "torso", f"{side}Pelvis", (0.0, s * 0.05, -0.085),
              hyp_axis, -1.14529, 0.740718, 4.16174, 3.348,
              mimic="LHipYawPitch" if side == "R" else "", inertial=inert["pelvis"]),
        Joint(f"{side}HipRoll", f"{side}Pelvis", f"{side}Hip", (0.0, 0.0, 0.0),
              (1, 0, 0), *hip_roll, 4.16174, 3.348, inertial=inert["hip"]),
        Joint(f"{side}HipPitch", f"{side}Hip", f"{side}Thigh", (0.0, 0.0, 0.0),
              (0, 1, 0), -1.53589, 0.48398, 6.40239, pitch_effort, inertial=inert["thigh"],
              shapes=(Shape("cylinder", (0.032, 0.050), (0.0, 0.0, -0.050)),)),
        Joint(f"{side}KneePitch", f"{side}Thigh", f"{side}Tibia", (0.0, 0.0, -0.1),
              (0, 1, 0), -0.0923279, 2.11255, 6.40239, pitch_effort, inertial=inert["tibia"],
              shapes=(Shape("cylinder", (0.030, 0.050), (0.005, 0.0, -0.050)),)),
        Joint(f"{side}AnklePitch", f"{side}Tibia", f"{side}AnklePitch", (0.0, 0.0, -0.1029),
              (0, 1, 0), *ankle_pitch, 6.40239, pitch_effort, inertial=inert["ankle"]),
        Joint(f"{side}AnkleRoll", f"{side}AnklePitch", f"{low}_ankle", (0.0, 0.0, 0.0),
              (1, 0, 0), *ankle_roll, 4.16174, 3.348, inertial=inert["foot"],
              shapes=(Shape("box", SOLE_SIZE, box_center),)),
        Joint(f"{low}_sole_joint", f"{low}_ankle", f"{low}_sole",
              (SOLE_OFFSET_X, s * SOLE_OFFSET_Y, sole_z), fixed=True),
    ]


def _head() -> list[Joint]:
    camera_xyz = XTION_OFFSET
    # optical frame: z forward-down, x right, y down; body rpy then the optical turn
    return [
        Joint("HeadYaw", "torso", "Neck", (0.0, 0.0, 0.1265), (0, 0, 1),
              -2.08567, 2.08567, 8.26797, 1.547,
              inertial=Inertial(0.07842, (-1e-05, 0.0, -0.02742),
                                (1.60324e-05, 1.70394e-05, 5.53372e-06))),
        Joint("HeadPitch", "Neck", "Head", (0.0, 0.0, 0.0), (0, 1, 0),
              -0.671952, 0.514872, 7.19407, 1.532,
              inertial=Inertial(0.60533, (-0.00112, 0.0, 0.05258),
                                (0.000957766, 0.000816836, 0.000984976)),
              shapes=(Shape("sphere", (0.060,), (0.0, 0.0, 0.050)),)),
        Joint("xtion_joint", "Head", "xtion", camera_xyz, rpy=(0.0, XTION_PITCH, 0.0),
              fixed=True, shapes=(Shape("box", XTION_SIZE),)),
        Joint("xtion_optical_joint", "xtion", "xtion_optical", (0.0, 0.0, 0.0),
              rpy=(-math.pi / 2.0, 0.0, -math.pi / 2.0), fixed=True),
    ]


def joints() -> list[Joint]:
    """Every joint of the model, depth first, children in name order.

    Name order at each branching matches how urdfdom (pinocchio) and pybullet
    number the joints, so that ``JOINT_NAMES`` is the same list in both.
    """
    imu = Joint("imu_joint", "torso", "imu", IMU_OFFSET, fixed=True)
    return _head() + _leg("L") + _arm("L") + _leg("R") + _arm("R") + [imu]


def _f(v: float) -> str:
    return f"{v:.10g}"


def _v(vs: tuple[float, ...]) -> str:
    return " ".join(_f(v) for v in vs)


def _link_xml(name: str, inertial: Inertial | None, shapes: tuple[Shape, ...]) -> str:
    lines = [f'  <link name="{name}">']
    # pybullet gives a link without <inertial> 1 kg: frames get an explicit zero mass
    m = inertial or Inertial(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    lines += [
        "    <inertial>",
        f'      <origin xyz="{_v(m.com)}" rpy="0 0 0"/>',
        f'      <mass value="{_f(m.mass)}"/>',
        f'      <inertia ixx="{_f(m.diag[0])}" ixy="0" ixz="0" iyy="{_f(m.diag[1])}" iyz="0"'
        f' izz="{_f(m.diag[2])}"/>',
        "    </inertial>",
    ]
    for shape in shapes:
        if shape.kind == "box":
            geom = f'<box size="{_v(shape.dims)}"/>'
        elif shape.kind == "sphere":
            geom = f'<sphere radius="{_f(shape.dims[0])}"/>'
        else:
            geom = f'<cylinder radius="{_f(shape.dims[0])}" length="{_f(shape.dims[1])}"/>'
        origin = f'<origin xyz="{_v(shape.xyz)}" rpy="{_v(shape.rpy)}"/>'
        lines += [f"    <visual>{origin}<geometry>{geom}</geometry></visual>",
                  f"    <collision>{origin}<geometry>{geom}</geometry></collision>"]
    lines.append("  </link>")
    return "\n".join(lines)


def _joint_xml(j: Joint) -> str:
    kind = "fixed" if j.fixed else "revolute"
    lines = [f'  <joint name="{j.name}" type="{kind}">',
             f'    <parent link="{j.parent}"/>',
             f'    <child link="{j.child}"/>',
             f'    <origin xyz="{_v(j.xyz)}" rpy="{_v(j.rpy)}"/>']
    if not j.fixed:
        lines += [f'    <axis xyz="{_v(j.axis)}"/>',
                  f'    <limit lower="{_f(j.lower)}" upper="{_f(j.upper)}"'
                  f' effort="{_f(j.effort)}" velocity="{_f(j.velocity)}"/>']
        if j.mimic:
            lines.append(f'    <mimic joint="{j.mimic}" multiplier="1" offset="0"/>')
    lines.append("  </joint>")
    return "\n".join(lines)


def urdf_text() -> str:
    """The whole URDF document."""
    parts = ['<?xml version="1.0"?>',
             "<!-- Generated by robot_sim/model/urdf_gen.py: do not edit by hand. -->",
             '<robot name="NaoH25V50">',
             _link_xml("torso", TORSO, TORSO_SHAPES)]
    for j in joints():
        parts.append(_joint_xml(j))
        parts.append(_link_xml(j.child, j.inertial, j.shapes))
    parts.append("</robot>")
    return "\n".join(parts) + "\n"


def write(path: str | os.PathLike[str] = DEFAULT_OUT) -> Path:
    """Write the URDF to ``path`` and return it."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(urdf_text())
    return out


def main() -> None:
    """Command line: write the URDF."""
    parser = argparse.ArgumentParser(description="Write the NAO v5 URDF.")
    parser.add_argument("--out", default=str(DEFAULT_OUT))
    print(write(parser.parse_args().out))


if __name__ == "__main__":
    main()
