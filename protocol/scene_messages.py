"""What changes the simulated world itself: a box moved by the simulator on command.

The world is not the robot: a real robot is never sent these. The simulator
(``stairs sim serve``) takes them so that a scene can change under a running
stack (issue 11: the map must forget where a box was and the planner route
around where it is). See ``protocol.message_base`` for what messages share and
SPEC.md for the wire form.
"""

from __future__ import annotations

from dataclasses import dataclass

from protocol.fields import Float, Int, Nullable, wire
from protocol.message_base import Message, register

MAX_PATCH_INDEX = 10_000  # [-] far above any World of Stairs (a few dozen patches)
MAX_BOX_SPEED = 2.0  # [m/s] a box pushed by a person, not thrown


@register
@dataclass(kw_only=True, eq=False)
class MoveBox(Message):
    """Slide one of the scenario's boxes to a new place (simulator only).

    The box keeps its size and height; it slides on the floor in a straight line
    at ``speed_mps`` (its yaw turning in proportion) until it stands at the
    target. A newer MoveBox of the same box replaces the move under way.

    Attributes:
        patch: Index of the box among the scenario's ``[[patch]]`` tables (0-based).
        x: Target centre x [m] (world).
        y: Target centre y [m] (world).
        yaw: Target heading [rad], or None to keep the box's heading.
        speed_mps: How fast the box slides [m/s].
    """

    patch: int = wire(Int(ge=0, le=MAX_PATCH_INDEX))
    x: float = wire(Float(ge=-1e3, le=1e3))
    y: float = wire(Float(ge=-1e3, le=1e3))
    yaw: float | None = wire(Nullable(Float(ge=-10.0, le=10.0)), default=None)
    speed_mps: float = wire(Float(gt=0.0, le=MAX_BOX_SPEED), default=0.2)


__all__ = ["MAX_BOX_SPEED", "MAX_PATCH_INDEX", "MoveBox"]
