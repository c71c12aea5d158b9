"""Gait parameters: step timing, the variable-height CoM IS-MPC and swing feet.

Defaults are the thesis' values (Ch. 4.6, see shared/reference/thesis-parameters.md);
where the thesis gives no number the default is ours and the field's ``doc`` says so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from protocol.errors import ConfigError
from protocol.message_base import CONTROL_PERIOD_S
from runtime.config import param

PEAK_SPEED_FACTOR = 3.75  # peak of the swing path's speed x (t_SS / distance) across a riser
_TICK_TOLERANCE = 1e-9  # [s] slack when checking durations against the control period


def _is_multiple(duration: float, period: float) -> bool:
    ratio = duration / period
    return abs(ratio - round(ratio)) < _TICK_TOLERANCE / period


@dataclass(frozen=True)
class TimingParams:
    """Footstep timing (thesis: T_s = 0.48 s = t_ss 0.30 s + t_ds 0.18 s, 100 Hz control)."""

    single_support: float = param(0.30, unit="s", gt=0.0, doc="t_SS")
    double_support: float = param(0.18, unit="s", gt=0.0, doc="t_DS")
    first_double_support: float = param(
        0.60, unit="s", gt=0.0,
        doc="(ours) double support that shifts the ZMP from the stance midpoint to the "
            "first support foot (0.48 s leaves the first QPs infeasible for omega < 6.5 1/s)")
    final_double_support: float = param(
        0.48, unit="s", gt=0.0,
        doc="(ours) double support that brings the ZMP back to the final stance midpoint")
    control_period: float = param(CONTROL_PERIOD_S, unit="s", gt=0.0,
                                  doc="MPC + IK period (NAO: 100 Hz)")
    max_swing_speed: float = param(
        0.5, unit="m/s", ge=0.0,
        doc="(ours) peak sole speed allowed on the shared swing path; a step whose swing would "
            "be faster gets a longer single support (0 = always t_SS, as in the thesis). The "
            "path moves the foot horizontally in the middle half of the swing, so its peak "
            "speed is 3.75 d / t_SS: a 20 cm swing in 0.30 s needs 3.4x NAO's hip pitch speed")

    max_level_swing_speed: float = param(
        0.0, unit="m/s", ge=0.0,
        doc="(ours) the same limit for a swing that stays on one level (0 = "
            "max_swing_speed); a swing across a riser keeps max_swing_speed. The simulated "
            "NAO uses 0.7 (SIMULATED_NAO_GAIT)")

    level_double_support: float = param(
        0.0, unit="s", ge=0.0,
        doc="(ours) t_DS between two swings that each stay on one level, with both feet of "
            "the stance on one level (0 = double_support); a transfer across a riser keeps "
            "double_support. Off for the simulated NAO (SIMULATED_NAO_GAIT says why)")

    zmp_slide: str = param(
        "linear", choices=("linear", "smooth"),
        doc="how the ZMP box slides from one foot to the other over a double support: at "
            "constant speed (thesis Fig. 4.5) or (ours) 'smooth', a cubic ease in and out "
            "(zero speed at both ends, 1.5 x the mean in the middle)")

    first_double_support_box: str = param(
        "sliding", choices=("sliding", "stance"),
        doc="the ZMP's box over the first double support: the box sliding from the stance "
            "midpoint to the first support foot (thesis Fig. 4.5), or (ours) 'stance': "
            "anywhere between the two feet, the part of their support polygon that is a box "
            "in the stance's frame, so the ZMP can first move under the swing foot and push "
            "the CoM towards the support foot (a first double support shorter than about "
            "0.4 s is infeasible with the sliding box: the CoM at rest cannot get moving)")
    stance_box_first_double_support: float = param(
        0.24, unit="s", gt=0.0,
        doc="(ours) the first double support with first_double_support_box = 'stance' "
            "(a staggered start stance, whose soles do not overlap along its heading, has no "
            "such box and keeps first_double_support)")

    max_zmp_shift_speed: float = param(
        0.0, unit="m/s", ge=0.0,
        doc="(ours) average speed of the box sliding from one foot to the other in double "
            "support; a wider shift gets a longer double support (0 = always t_DS). Long "
            "steps need it: the trailing leg is near full stretch while the CoM transfers")

    def double_support_for(self, shift: float, level: bool = False) -> float:
        """Double-support time [s] for a ZMP box shift of ``shift`` [m] (whole periods).

        ``level``: the stance and the swings before and after it stay on one level
        (``level_double_support`` applies).
        """
        duration = (self.level_double_support if level and self.level_double_support > 0.0
                    else self.double_support)
        if self.max_zmp_shift_speed > 0.0:
            needed = shift / self.max_zmp_shift_speed
            if needed > duration:
                duration = math.ceil(needed / self.control_period - 1e-9) * self.control_period
        return duration

    def single_support_for(self, distance: float, rise: float,
                           peak_factor: float = PEAK_SPEED_FACTOR, level: bool = False) -> float:
        """Single-support time [s] for a swing of ``distance`` [m] that rises ``rise`` [m].

        At least t_SS; longer (whole control periods) when the swing path's peak
        horizontal or vertical speed would exceed ``max_swing_speed``;
        ``peak_factor`` is the path's peak speed x (t_SS / distance)
        (runtime.swing.peak_speed_factor); ``level``: both footholds on one level
        (``max_level_swing_speed`` applies).
        """
        duration = self.single_support
        speed = (self.max_level_swing_speed if level and self.max_level_swing_speed > 0.0
                 else self.max_swing_speed)
        if speed > 0.0:
            needed = max(peak_factor * distance, PEAK_SPEED_FACTOR * rise) / speed
            if needed > duration:
                ticks = math.ceil(needed / self.control_period - 1e-9)
                duration = ticks * self.control_period
        return duration

    @property
    def step_duration(self) -> float:
        """T_s [s]: single plus double support."""
        return self.single_support + self.double_support

    def validate(self) -> None:
        """Every phase must last a whole number of control periods."""
        for name in ("single_support", "double_support", "first_double_support",
                     "final_double_support", "level_double_support",
                     "stance_box_first_double_support"):
            if not _is_multiple(getattr(self, name), self.control_period):
                raise ConfigError(
                    f"must be a multiple of control_period ({self.control_period} s), "
                    f"got {getattr(self, name)} s", field=name)


@dataclass(frozen=True)
class MpcParams:
    """Variable-height CoM IS-MPC (thesis Ch. 4.4-4.6)."""

    omega: float = param(6.68, unit="1/s", gt=0.0, doc="eta of (4.6); g/omega^2 ~ 0.22 m")
    gravity: float = param(9.81, unit="m/s^2", gt=0.0)
    sampling: float = param(0.06, unit="s", gt=0.0, doc="delta, input piecewise constant")
    horizon_steps: int = param(16, ge=2, le=200, doc="N; T_h = N delta = 0.96 s")
    box_x: float = param(0.05, unit="m", gt=0.0, doc="d_x^z before the shrink (4.19)")
    box_y: float = param(0.05, unit="m", gt=0.0, doc="d_y^z before the shrink (4.19)")
    box_z: float = param(0.05, unit="m", gt=0.0, doc="d_z^z, vertical ZMP freedom")
    com_height_min: float = param(
        0.20, unit="m", gt=0.0, doc="(ours) z_c^min of (4.19): lowest expected CoM height "
                                     "above the support foot")
    com_offset_max: float = param(
        0.0, unit="m", ge=0.0, doc="(ours) Delta x_c of (4.19): largest expected CoM offset "
                                   "from the support foot centre")
    zmp_weight: float = param(
        30.0, unit="1/s^2", ge=0.0,
        doc="(ours) beta: weight of the ZMP-to-footstep-centre term against the ZMP "
            "velocities in the cost (Ch. 4.5)")
    zmp_height_target: str = param(
        "support", choices=("support", "stance-mean"),
        doc="what the cost pulls the ZMP height to: the support footstep's height (thesis, "
            "Ch. 4.5) or (ours) the mean height of the two footholds, inside the same box: "
            "the CoM then stays lower while the other foot is on a lower step, which a "
            "short-legged robot's trailing leg needs to reach it")
    first_input: str = param(
        "sampling", choices=("sampling", "control-period"),
        doc="how long the horizon's first input lasts: one sampling interval delta, as in "
            "Algorithm 2 (its first 10 ms are applied; the box is also imposed at the end of "
            "the control period), or (ours) 'control-period': the first interval is split at "
            "the control period into two inputs, so the ZMP's next 10 ms and the rest of "
            "the first delta are planned apart (N + 1 inputs, same prediction instants)")
    solver_eps: float = param(1e-6, gt=0.0, doc="piqp eps_abs = eps_rel")
    solver_max_iter: int = param(100, ge=1)

    @property
    def com_height(self) -> float:
        """The CoM height above the ZMP at rest, g / omega^2 [m]."""
        return self.gravity / self.omega**2

    def shrunk_box(self) -> tuple[float, float, float]:
        """Box sizes (d~_x, d~_y, d_z) [m] after the shrink (4.19) into the cone."""
        ratio = self.box_z / self.com_height_min
        shrink = 1.0 - ratio / 2.0
        dx = self.box_x * shrink - ratio * self.com_offset_max
        dy = self.box_y * shrink - ratio * self.com_offset_max
        return dx, dy, self.box_z

    def validate(self) -> None:
        """The shrunk box must keep a positive size."""
        dx, dy, _ = self.shrunk_box()
        if dx <= 0.0 or dy <= 0.0:
            raise ConfigError(f"shrunk box (4.19) is empty ({dx:.4f} x {dy:.4f} m): lower "
                              "box_z or com_offset_max, or raise com_height_min",
                              field="box_z")
        if not math.isfinite(self.com_height):
            raise ConfigError("g / omega^2 is not finite", field="omega")


@dataclass(frozen=True)
class SwingParams:
    """Swing feet; the path itself is runtime.swing.swing_path."""

    default_apex: float = param(
        0.03, unit="m", gt=0.0, le=0.2,
        doc="(ours) apex above the higher foothold for footsteps without swing_height "
            "(hand-written scenario steps; 2 cm leaves a lagging toe too close to a 4 cm "
            "riser); the planner's own h_min..h_max otherwise")


@dataclass(frozen=True)
class LegReach:
    """How high the CoM may be for the legs to reach two footholds (NAO v5 URDF geometry).

    The variable-height MPC pulls the ZMP (so the CoM, g / omega^2 above it) to
    the mean height of the footholds. On a long step or one across a riser the
    lower foot is then out of reach of its leg: the trailing leg of a 17 cm
    step up a 4 cm riser would need 22 cm from hip to ankle, NAO's has 20.3 cm
    (thigh 0.100 m + tibia 0.1029 m). The CoM is then lowered to what both legs
    reach, with the CoM ``reach_fraction`` of the way from the lower foot to the
    higher one (where it is when the lower foot lifts off or touches down).
    """

    leg_length: float = param(0.197, unit="m", gt=0.0,
                              doc="hip to ankle, 97 % of NAO's 0.2029 m (a stretched knee "
                                  "is singular)")
    ankle_height: float = param(0.0452, unit="m", gt=0.0, doc="ankle above the sole (URDF)")
    hip_below_com: float = param(0.037, unit="m",
                                 doc="hip pitch axis below the CoM in NAO's stance (URDF)")
    reach_fraction: float = param(
        0.6, gt=0.0, le=1.0,
        doc="(ours) share of the horizontal distance between the footholds that the CoM "
            "is ahead of the lower foot where it must still reach it")
    enabled: bool = param(False, doc="(ours) lower the CoM where the legs need it (off: "
                                     "measured worse on full-width stairs)")

    def com_height_cap(self, a: np.ndarray, b: np.ndarray) -> float:
        """Highest CoM [m, world z] from which both legs reach footholds ``a`` and ``b``."""
        if not self.enabled:
            return math.inf
        lower, upper = (a, b) if float(a[2]) <= float(b[2]) else (b, a)
        spread = float(np.hypot(float(upper[0] - lower[0]), float(upper[1] - lower[1])))
        reach = self.reach_fraction * spread
        vertical = math.sqrt(max(self.leg_length**2 - reach**2, 0.0))
        return float(lower[2]) + self.ankle_height + vertical + self.hip_below_com


SIMULATED_NAO_GAIT = ("mpc.omega=6.14", "mpc.zmp_height_target=stance-mean",
                      "mpc.first_input=control-period",
                      "timing.max_level_swing_speed=0.7", "timing.zmp_slide=smooth",
                      "timing.first_double_support_box=stance")
"""GaitParams overrides (``--set`` syntax) for the simulated NAO, found in closed loop.

omega = 6.68 1/s (thesis) puts the CoM 0.22 m above the ZMP: the simulated NAO
then needs its knees near 2 rad and falls within a few steps; 6.14 1/s (0.26 m)
walks. ``stance-mean`` keeps the CoM lower while the trailing foot is still on
the lower step, which a 4 cm riser needs (NAO's leg is 0.20 m from hip to ankle).
Level swings up to 0.7 m/s (robot_sim.gait_trials, 2 start delays: every flat trial
within 2.7 mm; 0.7 m/s for every swing made 4 cm crossings fall 3 of 3).
``timing.zmp_slide = smooth``: the linear slide left the QP infeasible at the tick
before most lift-offs (19-65 fallbacks on six stored 34-65-step flat plans, 0-14
smooth); the hand-written full-width 4 cm stairs (``python -m robot_sim.gait_trials
--trial stairs-up-4cm-20cm --trial stairs-up-4cm-30cm``, 3 start delays) walk 6 of 6
against 3 of 6, the flat and turning trials 21 of 21 both ways; through the stack on
seeds 7000:7026 and the thesis set, paired with linear: 25 of 26 and 7 of 7 both ways,
worst landing per run median 4.8 against 4.6 mm.
``mpc.first_input = control-period``: with the thesis' 60 ms first input the QP failed
at the tick before some lift-offs (0-14 times on six stored 34-65-step flat plans) and
2-5 times as often with shorter double supports between level swings (the first input
must both hold the ZMP in the support box for 10 ms and reach the sliding box 60 ms
later); split at the control period, no QP failed on those plans, at 0.18 s or at
0.06-0.12 s (``stairs sim replay DIR --delay 5``), nor in the gait trials.
``timing.level_double_support`` stays off (0.18 s everywhere), and level swings at
0.7 m/s: the QP is feasible with shorter ones now, but the landings are not as good.
Through the stack on the same fresh generated worlds, from one frozen checkout
(``python bench/robustness.py --seeds 7200:7250 --sets generated --set
gait.controller.gait.timing.level_double_support=X --set
gait.controller.gait.timing.max_level_swing_speed=V``): 0.08 s and 0.8 m/s walked flat
at 0.53 s a step (stairs 0.67 s) but only 45 of 50 within 1 cm; 0.12 s and 0.8 m/s
0.63 s a step, 25 of 27; as shipped 0.76 s, 36 of 37 (worst landing per run on the 24
seeds all three walked: 6.1, 5.3 and 5.1 mm mean). The abrupt weight transfer of a
0.08 s double support shakes the support foot (8 mm transients at touch-down in a
replay of stairs-up-down-7205).
``timing.first_double_support_box = stance``: the walk starts after a 0.24 s double
support instead of 0.6 s (the sliding box leaves the first QPs infeasible below about
0.4 s). The 4 cm step down (``--trial stairs-down-4cm-25cm``, 3 start delays) lands
within 6.4-7.0 mm at 0.24 s and 6.2-7.0 mm at 0.3 s, against 7.9-9.1 mm with the
sliding box and 10.9-11.2 mm at 0.2 s (the support foot slips 2 mm sideways while the
CoM sets off).
"""


@dataclass(frozen=True)
class GaitParams:
    """Everything the gait generator needs."""

    timing: TimingParams = param(default_factory=TimingParams)
    mpc: MpcParams = param(default_factory=MpcParams)
    reach: LegReach = param(default_factory=LegReach)
    swing: SwingParams = param(default_factory=SwingParams)

    def validate(self) -> None:
        """Check the nested groups (the loader validates each one as it builds it)."""
        self.timing.validate()
        self.mpc.validate()
