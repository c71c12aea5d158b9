"""The simulator on the bus: ``stairs sim serve`` and ``stairs sim run``.

``run`` (DESIGN 4.3) starts the whole stack on one scenario (:mod:`robot_sim.scenario_run`)
and writes ``DIR/summary.json`` and ``DIR/run.rrd``; it exits 0 when the robot
reached the goal without falling, 1 otherwise, 2 on bad input.

``serve`` runs the sim daemon (:mod:`robot_sim.daemon`) until SIGTERM/SIGINT:
a NAO standing at the scenario's start, publishing RobotState at 100 Hz and
DepthFrame at the camera rate, applying JointCommands. ``--config`` reads a
TOML (``config/sim.toml``), ``--set key=value`` overrides one setting (e.g.
``--set camera.resolution=qvga``); ``--scenario``, ``--clock`` and ``--gui``
are shortcuts for the settings of the same name. Bad input is a one-line error
(exit 2) before anything starts.

``serve --move-box`` and ``run --move-box`` script a box's move
(:mod:`robot_sim.box_motion`); ``move-box PATCH X Y``
(:mod:`robot_sim.commands.move_box`) moves one in a running simulator, over
the bus.

``replay DIR`` (:mod:`robot_sim.commands.replay`) walks a run directory's
plan again in one process and splits each landing's error into support-foot
slip and step placement.
"""

from __future__ import annotations

import argparse
import json
import os

from robot_sim.commands import move_box as move_box_command
from robot_sim.commands import replay as replay_command
from runtime.config import load_config
from runtime.service import setup_logging


def add_arguments(parser: argparse.ArgumentParser, name: str) -> None:
    """Declare ``stairs sim serve`` (other subcommands plug in next to it)."""
    sub = parser.add_subparsers(dest="sim_command", required=True, parser_class=type(parser))
    serve = sub.add_parser("serve", help="run the simulated NAO + Xtion on the bus")
    serve.add_argument("--scenario", help="scenario TOML (DESIGN 4.2)")
    serve.add_argument("--clock", choices=("live", "lockstep"),
                       help="live: paced to wall time; lockstep: one period per JointCommand")
    serve.add_argument("--config", help="sim daemon TOML (default: built-in defaults)")
    serve.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                       help="override one setting (repeatable), e.g. --set camera.rate_hz=15")
    serve.add_argument("--gui", action="store_true", help="open pybullet's GUI (needs a display)")
    serve.add_argument("--judge-out", metavar="FILE",
                       help="write the referee's ground-truth findings here at exit")
    serve.add_argument("--move-box", action="append", default=[], metavar=MOVE_BOX_METAVAR,
                       help=MOVE_BOX_HELP)
    run = sub.add_parser("run", help="the whole stack on one scenario, judged (DESIGN 4.3)")
    run.add_argument("--scenario", required=True, help="scenario TOML (DESIGN 4.2)")
    run.add_argument("--out", required=True, help="directory for summary.json and run.rrd")
    view = run.add_mutually_exclusive_group()
    view.add_argument("--headless", action="store_true", default=True,
                      help="pybullet DIRECT, no window (the default)")
    view.add_argument("--gui", dest="headless", action="store_false",
                      help="open pybullet's GUI (needs a display)")
    run.add_argument("--timeout", type=float, default=900.0,
                     help="wall-time limit for the whole run [s]")
    run.add_argument("--move-box", action="append", default=[], metavar=MOVE_BOX_METAVAR,
                     help=MOVE_BOX_HELP)
    run.add_argument("--set", action="append", default=[], metavar="DAEMON.KEY=VALUE",
                     help="a setting of one daemon (sim, gait, planner, viz), repeatable: "
                          "e.g. --set planner.planner.algorithm=anytime")
    replay_parser = sub.add_parser(
        "replay", help="walk a run directory's plan again in one process, per-step drift")
    replay_command.add_arguments(replay_parser)
    move_parser = sub.add_parser(
        "move-box", help="slide a box of the running simulator's world (MoveBox on the bus)")
    move_box_command.add_arguments(move_parser)


MOVE_BOX_METAVAR = "WHEN:PATCH:X,Y[,YAW][@SPEED]"
MOVE_BOX_HELP = ("slide box PATCH (the scenario's [[patch]] index) to X,Y [m] (heading YAW "
                 "[rad], SPEED [m/s], default 0.2) once WHEN comes: 2.5s (robot time) or "
                 "0.8m (the robot this near the box); repeatable")


def _move_box_setting(scripts: list[str], scenario_path: str) -> str:
    """The sim daemon's ``move_box`` setting of the scripts (each checked: exit 2 if bad).

    A script must name a box of the scenario; the scenario's own scripts (``NAME.moves``)
    are checked too, before anything starts.
    """
    from protocol.errors import InputError
    from protocol.scenario import load_scenario
    from robot_sim.box_motion import check_order, moves_beside, parse_move_script

    boxes = len(load_scenario(scenario_path).patches) if scenario_path else None
    for text in [*scripts, *(moves_beside(scenario_path) if scenario_path else ())]:
        try:
            check_order(parse_move_script(text).order, boxes)
        except InputError as exc:
            raise InputError(f"{text!r}: {exc.detail}", field="--move-box") from None
    return f"move_box={json.dumps(list(scripts))}"


def _serve(args: argparse.Namespace) -> int:
    from robot_sim.daemon import SimDaemon, SimDaemonConfig

    overrides = list(args.set)
    if args.scenario:
        overrides.append(f"scenario={json.dumps(os.path.abspath(args.scenario))}")
    if args.clock:
        overrides.append(f'clock="{args.clock}"')
    if args.gui:
        overrides.append("gui=true")
    if args.judge_out:
        overrides.append(f"judge_out={json.dumps(os.path.abspath(args.judge_out))}")
    if args.move_box:  # (the daemon checks them against its scenario before it starts)
        overrides.append(_move_box_setting(args.move_box, ""))
    config = load_config(SimDaemonConfig, args.config, overrides)
    base_dir = os.path.dirname(os.path.abspath(args.config)) if args.config else ""
    daemon = SimDaemon(config, base_dir=base_dir)  # loads the scenario: errors before start
    setup_logging(config.log_level)
    return int(daemon.run())


def _run(args: argparse.Namespace) -> int:
    from protocol.scenario import load_scenario
    from robot_sim.scenario_run import RunOptions, daemon_overrides, run_scenario

    load_scenario(args.scenario)  # a bad file is a one-line error before anything starts
    setting = _move_box_setting(args.move_box, args.scenario)
    if args.move_box:
        args.set = [*args.set, f"sim.{setting}"]
    daemon_overrides(tuple(args.set))
    setup_logging("INFO")
    summary = run_scenario(RunOptions(scenario=args.scenario, out=args.out,
                                      headless=args.headless, timeout_s=args.timeout,
                                      extra=tuple(args.set)))
    print(json.dumps(summary, indent=2))
    return 0 if summary["reached_goal"] and not summary["fell"] else 1


COMMANDS = {"serve": _serve, "run": _run, "replay": replay_command.replay,
            "move-box": move_box_command.move_box}


def run(args: argparse.Namespace) -> int:
    """Run the chosen ``stairs sim`` subcommand; return the exit code."""
    return COMMANDS[args.sim_command](args)
