"""``stairs sim move-box PATCH X Y``: slide a box of the running simulator's world (issue 11).

Publishes one ``MoveBox`` on ``move_box`` (SPEC 6.5) to a running ``stairs sim
serve``: box PATCH (the scenario's ``[[patch]]`` index, 0-based) slides to
(X, Y) at ``--speed``. The world moves, never the robot. It waits until the
simulator's subscription is matched (exit 1 when none is within
``--wait``); bad input is one line and exit 2 before anything is sent. On a
secured bus only a client identity may send it (rule ``client-scene``).
"""

from __future__ import annotations

import argparse
import math
import time

from protocol import Keys, MoveBox
from protocol.errors import InputError
from robot_sim.box_motion import DEFAULT_SPEED_MPS, BoxMoveOrder, check_order
from runtime import client
from runtime.bus import Bus
from runtime.service import open_session

SUBSCRIBER_POLL_S = 0.05  # [s]
SETTLE_S = 0.3  # [s] after the match, before the put (the subscriber's route is declared)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the arguments of ``stairs sim move-box``."""
    parser.add_argument("patch", type=int, help="the box: index of the scenario's [[patch]]")
    parser.add_argument("x", type=float, help="target centre x [m] (world)")
    parser.add_argument("y", type=float, help="target centre y [m] (world)")
    parser.add_argument("--yaw", type=float, default=None,
                        help="target heading [rad] (default: keep the box's)")
    parser.add_argument("--speed", type=float, default=DEFAULT_SPEED_MPS,
                        help=f"sliding speed [m/s] (default {DEFAULT_SPEED_MPS})")
    parser.add_argument("--wait", type=float, default=5.0,
                        help="wait this long for the simulator's subscription [s]")
    client.add_arguments(parser, "move-box")


def move_box(args: argparse.Namespace) -> int:
    """Send the MoveBox; 0 once sent to a listening simulator, 1 when none listens."""
    order = BoxMoveOrder(patch=args.patch, x=args.x, y=args.y, yaw=args.yaw,
                         speed_mps=args.speed)
    check_order(order)
    if not (math.isfinite(args.wait) and args.wait > 0.0):
        raise InputError(f"must be a positive number of seconds, got {args.wait}",
                         field="--wait")
    bus_config, base_dir = client.client_bus(args)
    session = open_session(bus_config, base_dir)
    try:
        bus = Bus(session, Keys(robot=bus_config.robot), "client")
        publisher = bus.publisher(bus.keys.move_box, MoveBox)
        deadline = time.monotonic() + args.wait
        while not publisher.has_subscribers():
            if time.monotonic() > deadline:
                print(f"stairs sim move-box: no simulator subscribes to {bus.keys.move_box} "
                      f"within {args.wait:g} s")
                return 1
            time.sleep(SUBSCRIBER_POLL_S)
        time.sleep(SETTLE_S)
        publisher.put(MoveBox(patch=order.patch, x=order.x, y=order.y, yaw=order.yaw,
                              speed_mps=order.speed_mps))
        print(f"box {order.patch} to ({order.x:.3f}, {order.y:.3f}) at {order.speed_mps:g} m/s: "
              "sent")
        return 0
    finally:
        session.close()
