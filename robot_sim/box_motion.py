"""Boxes of the World of Stairs that move during a run (issue 11, the dynamic scene).

The simulator slides one of the scenario's boxes (its ``[[patch]]`` tables) to
a new place, on a bus command (``protocol.MoveBox``) or by a script given on
its command line (``stairs sim serve --move-box WHEN:PATCH:X,Y[,YAW]``): the
world changes, the robot does not. A box slides in a straight line on the
floor at a bounded speed, its heading turning in proportion, so that the
camera sees it on its way and the robot is pushed (not passed through) if it
stands in the way.

The scenario file itself is a fixed contract (DESIGN 4.2) whose readers refuse
unknown tables, so a scripted move is not written in it: it is given on the
command line, or written beside the scenario in ``NAME.moves`` (one script a
line, ``#`` comments; not a ``.toml``, so nothing takes it for a scenario),
which the simulator reads when its command line gives none. A script fires once,
at a time on the robot's clock (``2.5s``) or when the robot first comes within
a distance of the box's centre (``0.8m``, the world reacting to the robot: a
person pushing a box into its way).

Pure: poses in, poses out; the daemon puts the boxes where this says.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
from dataclasses import dataclass

from protocol.errors import InputError
from protocol.scenario import Patch, Scenario
from protocol.scene_messages import MAX_BOX_SPEED
from runtime.angles import wrap_angle

DEFAULT_SPEED_MPS = 0.2  # [m/s] a box pushed by hand
_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)"
_SCRIPT = re.compile(rf"^\s*({_NUMBER})\s*(s|m)\s*:\s*(\d+)\s*:\s*({_NUMBER})\s*,\s*({_NUMBER})"
                     rf"(?:\s*,\s*({_NUMBER}))?(?:\s*@\s*({_NUMBER}))?\s*$")


@dataclass(frozen=True)
class BoxPose:
    """Where a box stands: centre (x, y) [m] on the floor and heading yaw [rad]."""

    x: float
    y: float
    yaw: float


@dataclass(frozen=True)
class BoxMoveOrder:
    """Slide box ``patch`` to (x, y) and ``yaw`` (None: keep its heading) at ``speed_mps``."""

    patch: int
    x: float
    y: float
    yaw: float | None = None
    speed_mps: float = DEFAULT_SPEED_MPS


@dataclass(frozen=True)
class ScriptedMove:
    """A move that fires once: at robot time ``at_s`` [s], or when the robot is near.

    Attributes:
        order: The move.
        at_s: Robot clock [s] at which it fires (None: by distance).
        within_m: It fires when the robot's torso first comes this close [m] to the
            box's centre (horizontal distance; None: by time).
        text: The script as written (for logs).
    """

    order: BoxMoveOrder
    at_s: float | None = None
    within_m: float | None = None
    text: str = ""

    def due(self, t_s: float, robot_xy: tuple[float, float], box: BoxPose) -> bool:
        """Whether the script fires now (robot time ``t_s``, robot at ``robot_xy``)."""
        if self.at_s is not None:
            return t_s >= self.at_s
        assert self.within_m is not None
        return math.hypot(robot_xy[0] - box.x, robot_xy[1] - box.y) <= self.within_m


def parse_move_script(text: str) -> ScriptedMove:
    """Read ``WHEN:PATCH:X,Y[,YAW][@SPEED]``: WHEN ``2.5s`` (robot time) or ``0.8m`` (near).

    Raises:
        InputError: A script that does not read so (names it, field ``move_box``).
    """
    match = _SCRIPT.match(text) if isinstance(text, str) else None
    if match is None:
        raise InputError(f"expected WHEN:PATCH:X,Y[,YAW][@SPEED] with WHEN like 2.5s (robot "
                         f"time) or 0.8m (robot this near the box), got {text!r}",
                         field="move_box")
    when, unit, patch, x, y, yaw, speed = match.groups()
    order = BoxMoveOrder(patch=int(patch), x=float(x), y=float(y),
                         yaw=None if yaw is None else float(yaw),
                         speed_mps=DEFAULT_SPEED_MPS if speed is None else float(speed))
    check_order(order)
    value = float(when)
    if value < 0.0:
        raise InputError(f"WHEN must not be negative, got {text!r}", field="move_box")
    if unit == "s":
        return ScriptedMove(order, at_s=value, text=text.strip())
    return ScriptedMove(order, within_m=value, text=text.strip())


MOVES_SUFFIX = ".moves"  # NAME.moves beside NAME.toml: the scenario's scripted moves
MAX_MOVES_BYTES = 64 * 1024  # [bytes] a few lines


def moves_beside(scenario_path: str) -> tuple[str, ...]:
    """The scripts of ``NAME.moves`` beside the scenario file ``NAME.toml`` (none: empty).

    Raises:
        InputError: The file cannot be read, or a line is not a script (names the line).
    """
    stem, _ = os.path.splitext(scenario_path)
    path = stem + MOVES_SUFFIX
    if not scenario_path or not os.path.isfile(path):
        return ()
    try:
        with open(path, "rb") as handle:
            data = handle.read(MAX_MOVES_BYTES + 1)
        text = data.decode("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read ({exc})", source=path) from None
    if len(data) > MAX_MOVES_BYTES:
        raise InputError(f"larger than {MAX_MOVES_BYTES} bytes", source=path)
    scripts = []
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        try:
            parse_move_script(line)
        except InputError as exc:
            raise InputError(exc.detail, field=f"line {number}", source=path) from None
        scripts.append(line)
    return tuple(scripts)


def check_order(order: BoxMoveOrder, patch_count: int | None = None) -> None:
    """Refuse an order that names no box, or moves one too fast or to a non-finite place.

    Raises:
        InputError: Naming the field at fault.
    """
    if patch_count is not None and not 0 <= order.patch < patch_count:
        raise InputError(f"the scenario has {patch_count} boxes (0 to {patch_count - 1}), "
                         f"got {order.patch}", field="move_box.patch")
    if order.patch < 0:
        raise InputError(f"must not be negative, got {order.patch}", field="move_box.patch")
    for name in ("x", "y"):
        if not math.isfinite(getattr(order, name)):
            raise InputError("must be finite", field=f"move_box.{name}")
    if order.yaw is not None and not math.isfinite(order.yaw):
        raise InputError("must be finite", field="move_box.yaw")
    if not 0.0 < order.speed_mps <= MAX_BOX_SPEED:
        raise InputError(f"must be in (0, {MAX_BOX_SPEED}] m/s, got {order.speed_mps}",
                         field="move_box.speed_mps")


class SceneMotion:
    """The boxes' poses and the moves under way; stepped once per control period.

    Args:
        scenario: The world as the run started (its patches' poses are the start).
    """

    def __init__(self, scenario: Scenario) -> None:
        self.start = scenario
        self.poses = [BoxPose(p.center[0], p.center[1], p.yaw) for p in scenario.patches]
        self._moves: dict[int, BoxMoveOrder] = {}
        self.moved: set[int] = set()  # boxes that have left their place at least once

    @property
    def moving(self) -> bool:
        """Whether a box is on its way."""
        return bool(self._moves)

    def order(self, order: BoxMoveOrder) -> None:
        """Start (or replace) the move of one box.

        Raises:
            InputError: The order names no box of the scenario, or is out of range.
        """
        check_order(order, len(self.poses))
        self._moves[order.patch] = order

    def step(self, dt_s: float) -> list[int]:
        """Advance every move by ``dt_s`` [s]; return the boxes whose pose changed."""
        changed = []
        for index, order in list(self._moves.items()):
            pose = self.poses[index]
            dx, dy = order.x - pose.x, order.y - pose.y
            distance = math.hypot(dx, dy)
            target_yaw = pose.yaw if order.yaw is None else order.yaw
            turn = wrap_angle(target_yaw - pose.yaw)
            reach = order.speed_mps * dt_s  # [m] this period
            if distance <= reach:
                self.poses[index] = BoxPose(order.x, order.y, pose.yaw + turn)
                del self._moves[index]
            else:
                # the heading turns in proportion to the way slid (all of it at the end)
                share = reach / distance
                self.poses[index] = BoxPose(pose.x + share * dx, pose.y + share * dy,
                                            pose.yaw + share * turn)
            if self.poses[index] != pose:
                changed.append(index)
                self.moved.add(index)
        return changed

    def scenario(self) -> Scenario:
        """The world as it stands now: the start scenario with every box where it is."""
        patches = tuple(Patch((pose.x, pose.y), patch.size, patch.height, pose.yaw)
                        for patch, pose in zip(self.start.patches, self.poses, strict=True))
        return dataclasses.replace(self.start, patches=patches)


__all__ = ["DEFAULT_SPEED_MPS", "MOVES_SUFFIX", "BoxMoveOrder", "BoxPose", "SceneMotion",
           "ScriptedMove", "check_order", "moves_beside", "parse_move_script"]
