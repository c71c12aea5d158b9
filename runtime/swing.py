"""The swing-foot path: one function shared by the planner's R3 check and the gait.

The thesis builds the swing as a second-degree polynomial (a parabola along
the straight line between the footholds). Crossing a riser with short steps
puts the support toe within a few centimetres of it, so a foot that moves
forward while it rises hits the riser edge. This path therefore separates the
two motions in phase ``s`` (0 = lift-off, 1 = touch-down):

- vertical: quintic rise from the start height to the apex over
  ``s in [0, 1/2]``, quintic descent to the end height over ``[1/2, 1]``;
- horizontal (x, y, yaw): no motion for ``s < f`` and ``s > 1 - f``, a
  quintic blend in between, with ``f`` = :data:`LIFT_FRACTION` when the swing
  changes height (the foot must clear a riser before it moves towards it) and
  :data:`FLAT_LIFT_FRACTION` on level ground, where the foot moves forward as
  soon as it is off the floor (peak speed 2.3 instead of 3.75 times the mean:
  the same step in a shorter single support).

Both profiles are quintic smoothsteps, so the foot has zero velocity and zero
acceleration at lift-off and touch-down and lands exactly on the target pose.
The planner (R3) checks exactly these samples; the gait executes exactly
this function with ``s = t / t_ss``.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from runtime.angles import wrap_angle

LIFT_FRACTION = 0.25  # [-] share of the swing at each end with no horizontal motion
FLAT_LIFT_FRACTION = 0.1  # [-] the same for a swing that stays on one level
LEVEL_TOLERANCE = 0.005  # [m] footholds closer in height than this are on one level


def is_level(start: Pose, end: Pose) -> bool:
    """Both footholds on one level (within :data:`LEVEL_TOLERANCE`)."""
    return abs(float(np.asarray(end)[2]) - float(np.asarray(start)[2])) < LEVEL_TOLERANCE


def lift_fraction(start: Pose, end: Pose) -> float:
    """Share of the swing at each end with no horizontal motion, for these footholds."""
    return FLAT_LIFT_FRACTION if is_level(start, end) else LIFT_FRACTION


def peak_speed_factor(start: Pose, end: Pose) -> float:
    """Peak horizontal speed of the path x (single-support time / distance)."""
    return 1.875 / (1.0 - 2.0 * lift_fraction(start, end))

Pose = npt.ArrayLike  # (x [m], y [m], z [m], yaw [rad])


def smoothstep5(u: npt.ArrayLike) -> np.ndarray:
    """Quintic smoothstep of ``u`` clipped to [0, 1]: zero slope and curvature at both ends."""
    u = np.clip(u, 0.0, 1.0)
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


def _smoothstep5_d(u: np.ndarray) -> np.ndarray:
    inside = (u > 0.0) & (u < 1.0)
    return np.where(inside, 30.0 * u * u * (1.0 - u) ** 2, 0.0)


def apex_height(start: Pose, end: Pose, apex: float) -> float:
    """Absolute apex height [m]: ``apex`` [m] above the higher of the two footholds."""
    return float(max(np.asarray(start)[2], np.asarray(end)[2]) + apex)


def swing_path(start: Pose, end: Pose, apex: float, s: npt.ArrayLike) -> np.ndarray:
    """Sole-centre pose along the swing.

    Args:
        start: Lift-off pose (x, y, z, yaw) of the sole centre [m, rad].
        end: Touch-down pose (x, y, z, yaw) [m, rad].
        apex: Swing height [m] above the higher foothold (thesis h).
        s: Phase samples in [0, 1] (clipped).

    Returns:
        Array [len(s), 4] of (x, y, z, yaw).
    """
    p0 = np.asarray(start, dtype=np.float64)
    p1 = np.asarray(end, dtype=np.float64)
    phase = np.clip(np.atleast_1d(np.asarray(s, dtype=np.float64)), 0.0, 1.0)
    z_top = apex_height(p0, p1, apex)
    lift = lift_fraction(p0, p1)
    horizontal = smoothstep5((phase - lift) / (1.0 - 2.0 * lift))
    rising = phase < 0.5
    z = np.where(rising,
                 p0[2] + (z_top - p0[2]) * smoothstep5(phase / 0.5),
                 z_top + (p1[2] - z_top) * smoothstep5((phase - 0.5) / 0.5))
    dyaw = wrap_angle(float(p1[3] - p0[3]))
    out = np.empty((phase.size, 4))
    out[:, 0] = p0[0] + (p1[0] - p0[0]) * horizontal
    out[:, 1] = p0[1] + (p1[1] - p0[1]) * horizontal
    out[:, 2] = z
    out[:, 3] = p0[3] + dyaw * horizontal
    return out


def swing_velocity(start: Pose, end: Pose, apex: float, s: npt.ArrayLike) -> np.ndarray:
    """Derivative of :func:`swing_path` with respect to the phase ``s`` [m, rad per unit s].

    Divide by the single-support duration to get a velocity in time.
    """
    p0 = np.asarray(start, dtype=np.float64)
    p1 = np.asarray(end, dtype=np.float64)
    phase = np.clip(np.atleast_1d(np.asarray(s, dtype=np.float64)), 0.0, 1.0)
    z_top = apex_height(p0, p1, apex)
    lift = lift_fraction(p0, p1)
    span = 1.0 - 2.0 * lift
    dh = _smoothstep5_d((phase - lift) / span) / span
    rising = phase < 0.5
    dz = np.where(rising,
                  (z_top - p0[2]) * _smoothstep5_d(phase / 0.5) / 0.5,
                  (p1[2] - z_top) * _smoothstep5_d((phase - 0.5) / 0.5) / 0.5)
    dyaw = wrap_angle(float(p1[3] - p0[3]))
    out = np.empty((phase.size, 4))
    out[:, 0] = (p1[0] - p0[0]) * dh
    out[:, 1] = (p1[1] - p0[1]) * dh
    out[:, 2] = dz
    out[:, 3] = dyaw * dh
    return out


def sample_phases(samples: int) -> np.ndarray:
    """``samples`` evenly spaced phases from lift-off (0) to touch-down (1) inclusive."""
    if samples < 2:
        raise ValueError(f"samples: need at least 2, got {samples}")
    return np.linspace(0.0, 1.0, samples)
