"""The background supervisor process that ``stairs up`` starts (not meant to be run by hand).

``python -m runtime.supervisor --state-dir DIR --target NAME --units DIR... --root PATH``
Exit codes: 0 after a clean stop, 2 when the units cannot be used, 75 when
another supervisor already owns the state directory.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from pathlib import Path

from protocol.errors import InputError
from runtime.supervisor.state import StateDir, hold_lock
from runtime.supervisor.supervisor import Supervisor
from runtime.supervisor.units import load_target

EXIT_ALREADY_RUNNING = 75  # EX_TEMPFAIL


def main(argv: list[str] | None = None) -> int:
    """Run the supervisor in the foreground until SIGTERM/SIGINT."""
    parser = argparse.ArgumentParser(prog="python -m runtime.supervisor")
    parser.add_argument("--state-dir", required=True, type=Path)
    parser.add_argument("--target", required=True)
    parser.add_argument("--units", action="append", required=True, type=Path)
    parser.add_argument("--root", required=True, type=Path)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, stream=sys.stderr,
                        format="%(asctime)s.%(msecs)03d %(levelname)-7s %(name)s: %(message)s",
                        datefmt="%H:%M:%S")
    state = StateDir(args.state_dir)
    try:
        target, services = load_target(args.target, args.units, args.root)
    except InputError as exc:
        print(f"supervisor: error: {exc}", file=sys.stderr)
        return 2
    with hold_lock(state) as locked:
        if not locked:
            print(f"supervisor: another supervisor owns {state.path}", file=sys.stderr)
            return EXIT_ALREADY_RUNNING
        state.pid_file.write_text(f"{os.getpid()}\n")
        try:
            return Supervisor(target, services, state).run()
        finally:
            state.pid_file.unlink(missing_ok=True)


if __name__ == "__main__":
    sys.exit(main())
