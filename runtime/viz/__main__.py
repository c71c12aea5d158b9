"""Watch the running stack live: ``python -m runtime.viz [--spawn | --connect [URL] | --serve]``.

The viz bridge (``stairs daemon viz``) with its viewer chosen on the command
line: ``--spawn`` opens Rerun's native viewer in a window, ``--serve`` serves
the web viewer on http://127.0.0.1:9090 (``--set web_port=N`` to move it),
``--connect URL`` streams to a viewer already running (default
rerun+http://127.0.0.1:9876/proxy).

It runs beside the stack's own bridge (``stairs daemon viz``): it listens on
a free loopback port instead of the bridge's (and connects to the daemons'
endpoints of the Zenoh config) and writes no recording unless
``--recording PATH``. Other settings as
``stairs daemon viz``: ``--config FILE``, ``--set key=value``.
"""

from __future__ import annotations

import argparse
import sys

from protocol.errors import InputError
from runtime.daemons.cli import load_daemon
from runtime.service import setup_logging
from runtime.viz.viewer import grpc_url

EXIT_BAD_INPUT = 2


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The command line above."""
    parser = argparse.ArgumentParser(
        prog="python -m runtime.viz",
        description="Rerun bridge with a live viewer: the robot, its map, plans and plots.")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--spawn", action="store_true", help="open the native viewer in a window")
    mode.add_argument("--connect", nargs="?", const=grpc_url(9876), metavar="URL",
                      help="stream to a running viewer (default %(const)s)")
    mode.add_argument("--serve", action="store_true",
                      help="serve the web viewer on 127.0.0.1 (port: --set web_port=N)")
    parser.add_argument("--config", default=None, help="viz TOML (e.g. config/viz.toml)")
    parser.add_argument("--recording", default=None, metavar="PATH",
                        help="also write this .rrd (default: none)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override one setting (repeatable), e.g. --set bus.robot=nao2")
    return parser.parse_args(argv)


def overrides(args: argparse.Namespace) -> list[str]:
    """The ``--set`` overrides the flags stand for, then the user's own."""
    # beside a running stack: its own bridge keeps the listening port and the recording file
    out: list[str] = ['bus.listen=["tcp/127.0.0.1:0"]', "recording=''"]
    if args.spawn:
        out.append("viewer=spawn")
    elif args.serve:
        out.append("viewer=serve")
    elif args.connect is not None:
        out += ["viewer=connect", f"viewer_url={args.connect}"]
    if args.recording is not None:
        out.append(f"recording={args.recording}")
    return out + list(args.set)


def main(argv: list[str] | None = None) -> int:
    """Validate the settings, then run the bridge until SIGTERM/SIGINT."""
    args = parse_args(argv)
    try:
        service, config = load_daemon("viz", args.config, overrides(args))
    except InputError as exc:  # unknown key, bad value, unreadable TOML
        print(f"runtime.viz: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:
        print(f"runtime.viz: error: {exc.strerror}: {exc.filename}", file=sys.stderr)
        return EXIT_BAD_INPUT
    setup_logging(config.log_level)
    return int(service.run())


if __name__ == "__main__":
    sys.exit(main())
