"""The capability contract: what the gait can walk, one file both sides read.

``config/capability.toml`` (regenerated from closed-loop sweeps by ``stairs
capability sweep --out FILE``) says which footsteps the robot walks: where a
foot may land relative to the support foot, how far and how much turning one
swing may cover, how high a step may rise or drop and whether it may turn
meanwhile, and which pairs of consecutive steps are forbidden. The planner
plans only such steps (its catalogue and edge check); the gait daemon refuses
a plan with any other. It also holds the step timing and the control period
the gait runs (``[timing]``): the planner stamps its plans with it, and the
gait refuses a plan of any other timing.

Poses are sole centres (x, y, z [m], yaw [rad]). "Relative" means the landing
foot in the frame of the support foot (the other one) for a left foot, a right
foot mirrored (its lateral offset and yaw negated), as the primitive catalogue
is written: a left foot lands at positive lateral offsets, and a positive turn
points it away from the support foot (outward).

The rule itself, :func:`step_violation`, is one function: compiled by numba
for the planner's searches, run as plain Python (``py_func``, no compilation)
by :func:`check_plan`, so the robot's check and the planner's never disagree.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from protocol.errors import ConfigError
from protocol.message_base import CONTROL_PERIOD_S
from runtime.angles import wrap_angle
from runtime.config import load_config, param
from runtime.jit import njit, python_version

SHIPPED = Path(__file__).resolve().parent.parent / "config" / "capability.toml"


@dataclass
class ReachLimits:
    """Where the moving foot may land, relative to the support foot."""

    forward_max: float = param(0.10, unit="m", ge=0.0, doc="ahead of the support foot")
    level_forward_max: float = param(
        0.0, unit="m", ge=0.0,
        doc="ahead of the support foot for a step that stays on its level (both the support "
            "and the lift-off foothold within height.level_tolerance); 0 = forward_max")
    backward_max: float = param(0.06, unit="m", ge=0.0, doc="behind the support foot")
    lateral_min: float = param(0.105, unit="m", gt=0.0, doc="beside it (feet centres), least")
    lateral_max: float = param(0.125, unit="m", gt=0.0, doc="beside it, most")
    turn_out_max: float = param(0.27, unit="rad", ge=0.0,
                                doc="yaw relative to the support foot, pointing away from it")
    turn_in_max: float = param(0.01, unit="rad", ge=0.0,
                               doc="yaw relative to the support foot, pointing towards it")

    def validate(self) -> None:
        """The lateral range must not be empty."""
        if self.lateral_max < self.lateral_min:
            raise ConfigError(f"must be >= lateral_min ({self.lateral_min} m), got "
                              f"{self.lateral_max} m", field="lateral_max")


@dataclass
class SwingLimits:
    """What one swing may cover, from lift-off to touch-down of the moving foot."""

    length_max: float = param(0.21, unit="m", gt=0.0,
                              doc="planar distance between the foot's successive poses")
    turn_max: float = param(0.27, unit="rad", ge=0.0, doc="the foot's own yaw change")
    apex_max: float = param(0.07, unit="m", gt=0.0,
                            doc="highest swing apex above the higher foothold (the planner's "
                                "R3 apex search stops here; the thesis' h_max is 0.07 m)")


@dataclass
class HeightLimits:
    """Steps up and down (relative to the support foot)."""

    rise_max: float = param(0.04, unit="m", ge=0.0, doc="landing above the support foot")
    drop_max: float = param(0.04, unit="m", ge=0.0, doc="landing below the support foot")
    turn_rising_max: float = param(0.0, unit="rad", ge=0.0,
                                   doc="the moving foot's yaw change on a step up")
    turn_dropping_max: float = param(0.0, unit="rad", ge=0.0,
                                     doc="the moving foot's yaw change on a step down")
    level_tolerance: float = param(0.005, unit="m", ge=0.0,
                                   doc="height changes within this are level (map noise)")


@dataclass
class SequenceLimits:
    """Pairs of consecutive steps the robot cannot walk."""

    backward_after_forward_max: float = param(
        0.10, unit="m", ge=0.0,
        doc="a backward step only right after a forward step of at most this (after a long "
            "one the trailing foot would end far behind, the hip pitch at its limit)")
    turn_reversal: bool = param(False, doc="whether a step may turn the other way than the "
                                           "step before (a reversal inside one stride)")


_TICK_TOLERANCE = 1e-9  # [s] round-off allowed when a duration is a whole number of periods


@dataclass
class StepTiming:
    """The step timing the gait runs (thesis Ch. 4.6) and its control period."""

    single_support: float = param(0.30, unit="s", gt=0.0, doc="t_SS")
    double_support: float = param(0.18, unit="s", gt=0.0, doc="t_DS")
    control_period: float = param(CONTROL_PERIOD_S, unit="s", gt=0.0,
                                  doc="the robot's control tick (NAO: 100 Hz): RobotState.tick "
                                      "x this is the robot's clock")

    @property
    def step_duration(self) -> float:
        """T_s [s]: single plus double support."""
        return self.single_support + self.double_support

    def validate(self) -> None:
        """Each phase must last a whole number of control periods."""
        for name in ("single_support", "double_support"):
            ratio = getattr(self, name) / self.control_period
            if abs(ratio - round(ratio)) >= _TICK_TOLERANCE / self.control_period:
                raise ConfigError(f"must be a multiple of control_period "
                                  f"({self.control_period} s), got {getattr(self, name)} s",
                                  field=name)


@dataclass
class Capability:
    """What the gait can walk (``config/capability.toml``)."""

    robot: str = param("nao-v5 (simulated)", doc="the robot and controller measured")
    source: str = param("", doc="how the values were obtained")
    reach: ReachLimits = param(default_factory=ReachLimits)
    swing: SwingLimits = param(default_factory=SwingLimits)
    height: HeightLimits = param(default_factory=HeightLimits)
    sequence: SequenceLimits = param(default_factory=SequenceLimits)
    timing: StepTiming = param(default_factory=StepTiming)

    def rules(self) -> np.ndarray:
        """The limits packed for :func:`step_violation` (layout ``R_*``)."""
        out = np.zeros(R_SIZE)
        out[R_FORWARD_MAX] = self.reach.forward_max
        out[R_BACKWARD_MAX] = self.reach.backward_max
        out[R_LATERAL_MIN] = self.reach.lateral_min
        out[R_LATERAL_MAX] = self.reach.lateral_max
        out[R_TURN_OUT_MAX] = self.reach.turn_out_max
        out[R_TURN_IN_MAX] = self.reach.turn_in_max
        out[R_SWING_LENGTH_MAX] = self.swing.length_max
        out[R_SWING_TURN_MAX] = self.swing.turn_max
        out[R_RISE_MAX] = self.height.rise_max
        out[R_DROP_MAX] = self.height.drop_max
        out[R_TURN_RISING_MAX] = self.height.turn_rising_max
        out[R_TURN_DROPPING_MAX] = self.height.turn_dropping_max
        out[R_LEVEL_TOLERANCE] = self.height.level_tolerance
        out[R_BACKWARD_AFTER_FORWARD_MAX] = self.sequence.backward_after_forward_max
        out[R_TURN_REVERSAL] = 1.0 if self.sequence.turn_reversal else 0.0
        out[R_ENABLED] = 1.0
        out[R_LEVEL_FORWARD_MAX] = (self.reach.level_forward_max
                                    if self.reach.level_forward_max > 0.0
                                    else self.reach.forward_max)
        return out


# rules vector layout
(R_FORWARD_MAX, R_BACKWARD_MAX, R_LATERAL_MIN, R_LATERAL_MAX, R_TURN_OUT_MAX, R_TURN_IN_MAX,
 R_SWING_LENGTH_MAX, R_SWING_TURN_MAX, R_RISE_MAX, R_DROP_MAX, R_TURN_RISING_MAX,
 R_TURN_DROPPING_MAX, R_LEVEL_TOLERANCE, R_BACKWARD_AFTER_FORWARD_MAX, R_TURN_REVERSAL,
 R_ENABLED, R_LEVEL_FORWARD_MAX) = range(17)
R_SIZE = 17
NO_RULES = np.zeros(R_SIZE)  # R_ENABLED 0: every step passes

OK = 0
(FORWARD, BACKWARD, NARROW, WIDE, TURN_OUT, TURN_IN, SWING_LENGTH, SWING_TURN, RISE, DROP,
 TURN_RISING, TURN_DROPPING, BACKWARD_AFTER_LONG, TURN_REVERSAL, APEX, LEVEL_FORWARD) = range(1, 17)
_TOLERANCE = 1e-6  # [m, rad] round-off (map heights are float32)


def _relative(base: np.ndarray, x: float, y: float, yaw: float,
              mirror: bool) -> tuple[float, float, float]:
    """(forward, lateral, turn) of a pose in the frame of ``base``, mirrored for a right foot."""
    c, s = math.cos(base[3]), math.sin(base[3])
    dx, dy = x - base[0], y - base[1]
    sign = -1.0 if mirror else 1.0
    return c * dx + s * dy, sign * (-s * dx + c * dy), sign * wrap_angle(yaw - base[3])


@njit
def step_violation(support: np.ndarray, swing: np.ndarray, support_left: bool, x: float,
                   y: float, z: float, yaw: float, rules: np.ndarray) -> int:
    """The first rule a step breaks (a code of this module), or OK.

    The step moves the foot at ``swing`` (its lift-off pose) to (x, y, z, yaw)
    beside ``support`` (``support_left``: the support is the left foot). The
    step before it is read from the stance: it put the support foot where it
    is relative to the swing foot. ``z`` NaN skips the height rules (a search
    testing reach before it knows the landing height).

    Self-contained (only ``math``): ``step_violation.py_func`` runs it as plain
    Python without compiling anything (the gait daemon's check).
    """
    if rules[R_ENABLED] <= 0.0:
        return OK
    tol = _TOLERANCE
    two_pi = 2.0 * math.pi
    sign = -1.0 if support_left else 1.0  # a right foot moving: mirror
    c = math.cos(support[3])
    s = math.sin(support[3])
    forward = c * (x - support[0]) + s * (y - support[1])
    lateral = sign * (-s * (x - support[0]) + c * (y - support[1]))
    relative_yaw = yaw - support[3]
    relative_yaw -= two_pi * math.floor((relative_yaw + math.pi) / two_pi)
    turn = sign * relative_yaw
    if forward > rules[R_FORWARD_MAX] + tol:
        return FORWARD
    if -forward > rules[R_BACKWARD_MAX] + tol:
        return BACKWARD
    if lateral < rules[R_LATERAL_MIN] - tol:
        return NARROW
    if lateral > rules[R_LATERAL_MAX] + tol:
        return WIDE
    if turn > rules[R_TURN_OUT_MAX] + tol:
        return TURN_OUT
    if -turn > rules[R_TURN_IN_MAX] + tol:
        return TURN_IN
    if math.hypot(x - swing[0], y - swing[1]) > rules[R_SWING_LENGTH_MAX] + tol:
        return SWING_LENGTH
    rotation = yaw - swing[3]
    rotation = abs(rotation - two_pi * math.floor((rotation + math.pi) / two_pi))
    if rotation > rules[R_SWING_TURN_MAX] + tol:
        return SWING_TURN
    # the step before put the support foot where it is, relative to the swing foot
    cw = math.cos(swing[3])
    sw = math.sin(swing[3])
    prev_forward = cw * (support[0] - swing[0]) + sw * (support[1] - swing[1])
    if forward < -tol and prev_forward > rules[R_BACKWARD_AFTER_FORWARD_MAX] + tol:
        return BACKWARD_AFTER_LONG
    if rules[R_TURN_REVERSAL] <= 0.0:
        before = support[3] - swing[3]  # world yaw, + counter-clockwise
        before -= two_pi * math.floor((before + math.pi) / two_pi)
        now = relative_yaw
        if (before > 1e-3 and now < -1e-3) or (before < -1e-3 and now > 1e-3):
            return TURN_REVERSAL
    if not math.isnan(z):
        rise = z - support[2]
        if rise > rules[R_RISE_MAX] + tol:
            return RISE
        if -rise > rules[R_DROP_MAX] + tol:
            return DROP
        if rise > rules[R_LEVEL_TOLERANCE] and rotation > rules[R_TURN_RISING_MAX] + tol:
            return TURN_RISING
        if -rise > rules[R_LEVEL_TOLERANCE] and rotation > rules[R_TURN_DROPPING_MAX] + tol:
            return TURN_DROPPING
        level = (abs(rise) <= rules[R_LEVEL_TOLERANCE]
                 and abs(z - swing[2]) <= rules[R_LEVEL_TOLERANCE])
        if level and forward > rules[R_LEVEL_FORWARD_MAX] + tol:
            return LEVEL_FORWARD
    return OK


REASONS = {
    FORWARD: "{forward:.3f} m along the other foot is out of reach (reach.forward_max {fmax} m)",
    BACKWARD: "{back:.3f} m behind the other foot is out of reach (reach.backward_max {bmax} m)",
    NARROW: "{lateral:.3f} m sideways is out of reach, too close or crossing "
            "(reach.lateral_min {lmin} m)",
    WIDE: "{lateral:.3f} m sideways is out of reach (reach.lateral_max {lmax} m)",
    TURN_OUT: "turns {turn_deg:.1f} deg from the other foot (reach.turn_out_max {tout_deg:.1f} "
              "deg)",
    TURN_IN: "turns {turn_in_deg:.1f} deg towards the other foot (reach.turn_in_max "
             "{tin_deg:.1f} deg)",
    SWING_LENGTH: "swings {swing:.3f} m (swing.length_max {smax} m)",
    SWING_TURN: "the foot turns {rotation_deg:.1f} deg in one swing (swing.turn_max "
                "{srot_deg:.1f} deg)",
    BACKWARD_AFTER_LONG: "a backward step right after a {prev:.3f} m forward one "
                         "(sequence.backward_after_forward_max {bafm} m)",
    TURN_REVERSAL: "turns the other way than the step before (sequence.turn_reversal = false)",
    RISE: "height step {rise:.3f} m too large (height.rise_max {rmax} m)",
    DROP: "height step {rise:.3f} m too large (height.drop_max {dmax} m)",
    TURN_RISING: "turns {rotation_deg:.1f} deg while stepping up (height.turn_rising_max "
                 "{trise_deg:.1f} deg)",
    TURN_DROPPING: "turns {rotation_deg:.1f} deg while stepping down "
                   "(height.turn_dropping_max {tdrop_deg:.1f} deg)",
    APEX: "swings {apex:.3f} m high (swing.apex_max {amax} m)",
    LEVEL_FORWARD: "{forward:.3f} m along the other foot on one level is out of reach "
                   "(reach.level_forward_max {lfmax} m)",
}


@dataclass(frozen=True)
class Violation:
    """A footstep the robot cannot walk: its index in the plan and why."""

    index: int
    code: int
    reason: str

    def __str__(self) -> str:
        return f"footsteps[{self.index}]: {self.reason}"


class StepLike(Protocol):
    """Anything with a side and a landing pose (planner, protocol or scenario footsteps)."""

    side: Any
    x: float
    y: float
    z: float
    yaw: float


def _reason(code: int, cap: Capability, support: np.ndarray, swing: np.ndarray,
            support_left: bool, target: np.ndarray, apex: float = 0.0) -> str:
    forward, lateral, turn = _relative(support, target[0], target[1], target[3], support_left)
    prev, _, _ = _relative(swing, support[0], support[1], support[3], not support_left)
    rotation = abs(wrap_angle(target[3] - swing[3]))
    r, s, h, q = cap.reach, cap.swing, cap.height, cap.sequence
    return REASONS[code].format(
        forward=forward, back=-forward, lateral=lateral, turn_deg=math.degrees(turn),
        turn_in_deg=-math.degrees(turn), swing=math.hypot(target[0] - swing[0],
                                                          target[1] - swing[1]),
        rotation_deg=math.degrees(rotation), prev=prev, rise=target[2] - support[2],
        fmax=r.forward_max, bmax=r.backward_max, lmin=r.lateral_min, lmax=r.lateral_max,
        tout_deg=math.degrees(r.turn_out_max), tin_deg=math.degrees(r.turn_in_max),
        smax=s.length_max, srot_deg=math.degrees(s.turn_max), bafm=q.backward_after_forward_max,
        rmax=h.rise_max, dmax=h.drop_max, trise_deg=math.degrees(h.turn_rising_max),
        tdrop_deg=math.degrees(h.turn_dropping_max), apex=apex, amax=s.apex_max,
        lfmax=r.level_forward_max or r.forward_max)


def check_plan(capability: Capability, start_left: npt.ArrayLike, start_right: npt.ArrayLike,
               footsteps: Iterable[StepLike]) -> list[Violation]:
    """Every footstep of a plan the robot cannot walk ([] when it can walk them all).

    Args:
        capability: The contract.
        start_left: Left sole pose (x, y, z, yaw) at the start.
        start_right: Right sole pose at the start.
        footsteps: In execution order; each moves ``side`` ("left"/"right") to
            its (x, y, z, yaw); a ``swing_height`` [m] attribute, where a step has
            one, is its apex (checked against ``swing.apex_max``).
    """
    rules = capability.rules()
    feet = {"left": np.asarray(start_left, dtype=np.float64),
            "right": np.asarray(start_right, dtype=np.float64)}
    out = []
    rule = python_version(step_violation)  # the same source, uncompiled: no JIT on the robot
    for i, step in enumerate(footsteps):
        side = str(step.side)
        other = "right" if side == "left" else "left"
        target = np.array([step.x, step.y, step.z, step.yaw], dtype=np.float64)
        support_left = other == "left"
        code = rule(feet[other], feet[side], support_left, target[0], target[1], target[2],
                    target[3], rules)
        apex = getattr(step, "swing_height", None)
        if code == OK and apex is not None and float(apex) > capability.swing.apex_max + _TOLERANCE:
            code = APEX
        if code != OK:
            out.append(Violation(i, code, _reason(code, capability, feet[other], feet[side],
                                                  support_left, target,
                                                  float(apex) if apex is not None else 0.0)))
        feet[side] = target
    return out


def load_capability(path: str | os.PathLike[str] = SHIPPED) -> Capability:
    """Read and validate a capability file (ConfigError naming the key and the file)."""
    return load_config(Capability, path)


def resolve(path: str, base_dir: str = "") -> Path:
    """``path`` relative to ``base_dir`` (a config file's folder) unless it is absolute.

    Without a ``base_dir`` (a configuration built in code) relative paths start
    at the project's ``config/`` folder, where the shipped files are.
    """
    candidate = Path(path)
    if not candidate.is_absolute():
        candidate = Path(base_dir or SHIPPED.parent) / candidate
    return candidate


__all__ = ["NO_RULES", "SHIPPED", "Capability", "HeightLimits", "ReachLimits",
           "SequenceLimits", "StepTiming", "SwingLimits", "Violation", "check_plan",
           "load_capability", "resolve", "step_violation"]
