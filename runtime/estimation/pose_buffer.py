"""A short history of stamped robot poses, looked up at a time as tf2 looks up a transform.

A depth frame is captured at one instant and arrives later; the pose that places
it in the map is the one estimated at its capture stamp, not the newest one.
:class:`PoseBuffer` keeps the last few seconds of base poses (position,
orientation, covariance) and joint angles on the robot's clock and interpolates
between the two samples around the asked stamp (linear in position, joints and
covariance, spherical in orientation). A stamp outside the buffer is an
:class:`ExtrapolationError` carrying the stamp and the buffer's span, as tf2's
``ExtrapolationException``: the caller waits for the pose or drops the frame.

Pure: numpy in, numpy out; stamps are arguments.
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass

import numpy as np


class ExtrapolationError(LookupError):
    """A lookup outside the buffered span.

    Attributes:
        stamp_s: The time asked for [s].
        oldest_s: The oldest buffered stamp [s] (NaN when empty).
        newest_s: The newest buffered stamp [s] (NaN when empty).
    """

    def __init__(self, stamp_s: float, oldest_s: float, newest_s: float) -> None:
        where = ("the buffer is empty" if math.isnan(oldest_s) else
                 f"the buffer holds {oldest_s:.3f} .. {newest_s:.3f} s")
        super().__init__(f"no pose at {stamp_s:.3f} s: {where}")
        self.stamp_s = stamp_s
        self.oldest_s = oldest_s
        self.newest_s = newest_s

    @property
    def too_new(self) -> bool:
        """The stamp is past the newest pose (it may still come)."""
        return not math.isnan(self.newest_s) and self.stamp_s > self.newest_s


@dataclass(frozen=True)
class StampedPose:
    """The robot at one instant.

    Attributes:
        stamp_s: Robot clock [s].
        position: Torso origin [3] [m], world.
        quaternion: Torso orientation (x, y, z, w) [4], world.
        covariance: [6, 6] over (position [m], world rotation vector [rad]).
        joints: Joint encoder angles [N] [rad] (URDF order).
    """

    stamp_s: float
    position: np.ndarray
    quaternion: np.ndarray
    covariance: np.ndarray
    joints: np.ndarray


def _slerp(q0: np.ndarray, q1: np.ndarray, u: float) -> np.ndarray:
    """Spherical interpolation between unit quaternions (x, y, z, w), shortest way."""
    dot = float(np.dot(q0, q1))
    if dot < 0.0:
        q1, dot = -q1, -dot
    if dot > 0.9995:  # nearly equal: normalised lerp is exact to 1e-7
        out = q0 + u * (q1 - q0)
        return out / np.linalg.norm(out)
    theta = math.acos(min(1.0, dot))
    s = math.sin(theta)
    return (math.sin((1.0 - u) * theta) / s) * q0 + (math.sin(u * theta) / s) * q1


class PoseBuffer:
    """The last ``span_s`` seconds of poses and of joint angles, each added as it comes.

    Poses (the state estimate) and joint angles (the encoders) come in separate
    messages for the same tick; each has its own history, and :meth:`lookup`
    interpolates both at the asked stamp.

    Args:
        span_s: History kept [s] (tf2 keeps 10 s; a depth frame is at most a few
            periods old).
    """

    def __init__(self, span_s: float = 2.0) -> None:
        if not span_s > 0.0:
            raise ValueError(f"span_s: must be positive, got {span_s}")
        self.span_s = span_s
        self._pose_t: deque[float] = deque()
        self._poses: deque[np.ndarray] = deque()  # (3 + 4 + 36,) per stamp
        self._joint_t: deque[float] = deque()
        self._joints: deque[np.ndarray] = deque()

    @staticmethod
    def _append(times: deque[float], values: deque[np.ndarray], stamp_s: float,
                value: np.ndarray, span_s: float) -> bool:
        if not math.isfinite(stamp_s) or not np.all(np.isfinite(value)):
            return False
        if times and stamp_s <= times[-1]:
            if stamp_s == times[-1]:
                values[-1] = value  # the same tick again (a re-sent state): the newest wins
                return True
            return False  # out of order: older than what we have
        times.append(stamp_s)
        values.append(value)
        while times and times[0] < stamp_s - span_s:
            times.popleft()
            values.popleft()
        return True

    def add_pose(self, stamp_s: float, position: np.ndarray, quaternion: np.ndarray,
                 covariance: np.ndarray) -> bool:
        """Buffer one pose estimate; False (not kept) if older than the newest or not finite."""
        q = np.asarray(quaternion, dtype=np.float64)
        norm = float(np.linalg.norm(q))
        if not norm > 0.0:
            return False
        packed = np.concatenate([np.asarray(position, dtype=np.float64).reshape(3), q / norm,
                                 np.asarray(covariance, dtype=np.float64).reshape(36)])
        return self._append(self._pose_t, self._poses, float(stamp_s), packed, self.span_s)

    def add_joints(self, stamp_s: float, joints: np.ndarray) -> bool:
        """Buffer one set of joint angles; False if older than the newest or not finite."""
        return self._append(self._joint_t, self._joints, float(stamp_s),
                            np.asarray(joints, dtype=np.float64).copy(), self.span_s)

    @property
    def newest_pose_s(self) -> float:
        """Stamp of the newest pose [s] (NaN when none)."""
        return self._pose_t[-1] if self._pose_t else math.nan

    def _around(self, times: deque[float], values: deque[np.ndarray], stamp_s: float
                ) -> tuple[np.ndarray, np.ndarray, float]:
        if not times or stamp_s < times[0] or stamp_s > times[-1]:
            oldest = times[0] if times else math.nan
            newest = times[-1] if times else math.nan
            raise ExtrapolationError(stamp_s, oldest, newest)
        i = bisect.bisect_left(times, stamp_s)
        if times[i] == stamp_s:
            return values[i], values[i], 0.0
        t0, t1 = times[i - 1], times[i]
        return values[i - 1], values[i], (stamp_s - t0) / (t1 - t0)

    def lookup(self, stamp_s: float) -> StampedPose:
        """The pose and joint angles at ``stamp_s`` [s], interpolated.

        Raises:
            ExtrapolationError: ``stamp_s`` is outside the poses or the joints buffered.
        """
        a, b, u = self._around(self._pose_t, self._poses, stamp_s)
        ja, jb, v = self._around(self._joint_t, self._joints, stamp_s)
        position = a[:3] + u * (b[:3] - a[:3])
        quaternion = _slerp(a[3:7], b[3:7], u)
        covariance = (a[7:] + u * (b[7:] - a[7:])).reshape(6, 6)
        joints = ja + v * (jb - ja)
        return StampedPose(stamp_s, position, quaternion, covariance, joints)


__all__ = ["ExtrapolationError", "PoseBuffer", "StampedPose"]
