"""What the robot's driver does when joint commands stop: hold, then put the lifted foot down.

A real NAO's motion board holds the last targets when its controller goes
quiet; a robot whose controller hung mid-swing is then left standing on one
foot, its centre of mass moving on over a support that no longer follows it:
it tips onto the lifted foot, or stands on one leg until someone comes.
Measured offline (``bench/faults.py --phases stalls``: the walking controller
in the pybullet closed loop stopped every 0.1 s of a flat walk and every 0.2 s
of the 4 cm staircase, 62 stops, the targets then held 3 s): 22 of 62 still
on one foot after 3 s, torso tilts up to 24 deg (and 1 fall in 48 stops 50 ms
apart over the flat walk, in a sweep while this was designed).

The driver here does what a safety layer on the motion board would:

1. while commands come, it follows them;
2. after ``timeout_s`` of the robot's clock without one (once any has come),
   it stops following: while both feet carry load it holds where it is
   (double support is the safe posture); while one foot carries none it
   lowers that foot, lengthening its leg along the hip-ankle line at
   ``lower_rate`` (knee straightened, hip and ankle pitch by half as much
   each, so the sole keeps its attitude and the foot moves straight away from
   the hip, down onto the floor or the step under it), until the foot carries
   load (again, should the robot rock back onto the other foot); a leg
   straight and still in the air (a foot over a lower step) makes the standing
   leg bend the same way instead (the body comes straight down over the
   standing foot), to ``CROUCH_KNEE`` at most; the arms hold;
3. holding, it follows commands again only from a controller that starts
   from where the robot is: the first command whose targets are all within
   ``rearm_tolerance_rad`` of the measured joints (a restarted gait daemon
   holding where the robot stands). A controller that went on from before
   the stall, still commanding a swing, is refused and counted; so is any
   command while a foot is coming down.

Lowering the foot rather than ramping every joint to a standing posture:
on a staircase, mid-step-up, a ramp to the standing posture (or the swing
leg to the stance leg's angles) swept the foot back into the riser and fell
(6 in 75 stops over the 4 cm staircase, design sweep); this driver: 0 falls
in the 62 stops, all on both feet within 1.4 s (docs/reliability.md, "A gait
loop stalled").

Pure: numpy in, numpy out; the caller says what the sensors read.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from runtime.config import param

LEGS = ("left", "right")
PREFIX = {"left": "L", "right": "R"}
STRAIGHT_KNEE = 0.0  # [rad] a leg lengthened this far is as long as it gets
CROUCH_KNEE = 1.8  # [rad] the standing leg bends at most this far to bring the other foot down


def other_leg(side: str) -> str:
    """The leg that is not ``side``."""
    return "right" if side == "left" else "left"


class DriverMode(enum.StrEnum):
    """Whom the robot's joints follow."""

    FOLLOWING = "following"  # the controller's commands
    LOWERING = "lowering"  # commands stopped: the lifted foot goes down
    HOLDING = "holding"  # commands stopped: the safe posture, until a controller starts from it


@dataclass
class CommandLossParams:
    """The driver's response to commands that stop (``[command_loss]`` of ``config/sim.toml``)."""

    timeout_s: float = param(0.3, unit="s", ge=0.0,
                             doc="robot time without a JointCommand before the driver stops "
                                 "holding the last targets (0: hold them for ever, as NAO's "
                                 "motion board does)")
    lower_rate: float = param(1.0, unit="rad/s", gt=0.0, le=5.0,
                              doc="how fast the lifted leg lengthens (knee angle; the foot "
                                  "comes down about 5 cm/s)")
    contact_force: float = param(5.0, unit="N", gt=0.0,
                                 doc="a foot whose sensors carry this much is on the ground")
    rearm_tolerance_rad: float = param(
        0.1, unit="rad", gt=0.0,
        doc="after a command loss, a command is followed again once all its targets are this "
            "close to the measured joints (a controller that starts from where the robot is)")


class CommandLoss:
    """The driver's state across control periods: follow, lower the lifted foot, hold.

    Args:
        joint_names: The robot's joints, in the order of every array here.
        params: Timeout, lowering rate, contact force, re-arm tolerance.
        period_s: The control period [s] (one call of :meth:`targets` each).
    """

    def __init__(self, joint_names: tuple[str, ...] | list[str], params: CommandLossParams,
                 period_s: float) -> None:
        self.params = params
        self.period_s = period_s
        self.mode = DriverMode.FOLLOWING
        self.engagements = 0  # command losses so far
        self.refused = 0  # commands refused while not following
        self._silent_s = 0.0  # [s] robot time since the last command followed
        self._followed_any = False
        index = {name: i for i, name in enumerate(joint_names)}
        self._leg = {side: (index[f"{PREFIX[side]}HipPitch"], index[f"{PREFIX[side]}KneePitch"],
                            index[f"{PREFIX[side]}AnklePitch"]) for side in LEGS}

    @property
    def following(self) -> bool:
        """Whether commands are followed."""
        return self.mode == DriverMode.FOLLOWING

    def accept(self, targets: np.ndarray, measured: np.ndarray) -> bool:
        """A command arrived with these (complete) targets: whether to follow it.

        Always while following; while lowering never; while holding, only a command
        that starts from where the robot is (every target within the tolerance of the
        measured joints), which hands the joints back to the controller.
        """
        if self.mode == DriverMode.HOLDING and float(np.max(np.abs(
                np.asarray(targets) - np.asarray(measured)))) <= self.params.rearm_tolerance_rad:
            self.mode = DriverMode.FOLLOWING
        if self.mode != DriverMode.FOLLOWING:
            self.refused += 1
            return False
        self._silent_s = 0.0
        self._followed_any = True
        return True

    def targets(self, held: np.ndarray, foot_force: dict[str, float]) -> np.ndarray:
        """The targets of a period that follows no command (``held``: the last ones).

        Args:
            held: The targets the joints hold now (the last command's, or the posture
                being taken).
            foot_force: The load each foot's sensors read now [N] (``left``, ``right``).

        Returns:
            The targets for this period: ``held`` itself, or the lifted leg a little longer.
        """
        self._silent_s += self.period_s
        if self.mode == DriverMode.FOLLOWING:
            timeout = self.params.timeout_s
            if timeout <= 0.0 or not self._followed_any or self._silent_s < timeout - 1e-9:
                return held
            self.engagements += 1
        # after the loss, every period: a foot without load (the other one loaded) comes
        # down, also one that lost its load again once it had touched (the robot rocking
        # back onto the other foot); double support, or a leg as long as it gets, is held
        lifted = [side for side in LEGS if foot_force[side] < self.params.contact_force]
        out = np.array(held, dtype=np.float64)
        if len(lifted) == 1:
            rate = self.params.lower_rate * self.period_s  # [rad] of knee this period
            hip, knee, ankle = self._leg[lifted[0]]
            step = min(rate, max(0.0, out[knee] - STRAIGHT_KNEE))
            if step <= 0.0:  # straight and still in the air (a step down): the standing
                hip, knee, ankle = self._leg[other_leg(lifted[0])]  # leg bends instead
                step = -min(rate, max(0.0, CROUCH_KNEE - out[knee]))
            if step != 0.0:
                # the knee straightens (bends) by step; hip and ankle pitch by step / 2 each
                # keep the hip-ankle direction and the sole's attitude (thigh and shank of
                # equal length): the lifted foot moves straight away from the hip, or the
                # body straight down over the standing foot
                out[knee] -= step
                out[hip] += 0.5 * step
                out[ankle] += 0.5 * step
                self.mode = DriverMode.LOWERING
                return out
        self.mode = DriverMode.HOLDING
        return out


__all__ = ["CommandLoss", "CommandLossParams", "DriverMode"]
