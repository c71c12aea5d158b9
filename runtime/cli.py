"""The `stairs` console script: one entry point, subcommands from entry points.

Subcommands are discovered through the ``stairs.commands`` entry point group
(see pyproject.toml) so that runtime/ never names robot_sim/: the simulator's
commands (``sim``, ``scenario``, ``map``) plug in like any third-party one.
The supervisor's (``up``, ``ps``, ``down``, ``logs``) are runtime's own and
built in. Each command module provides ``add_arguments(parser, name)`` and
``run(args) -> int``; a module serving several commands gives each its own
help with ``COMMAND_HELP = {name: (one line, description)}``, otherwise the
first line of its docstring is the help.

Exit codes: 0 success, 2 bad input (one line on stderr, no traceback), other
codes as each command documents (``plan``: 3 when no plan is found).
"""

from __future__ import annotations

import argparse
import importlib
import re
import sys
from importlib.metadata import entry_points
from types import ModuleType

from protocol.errors import InputError

EXIT_OK = 0
EXIT_BAD_INPUT = 2

DESCRIPTION = """\
Plan and execute NAO gaits in a World of Stairs: map, plan, walk, simulate.

A first goal in three commands:
  stairs up             start the daemons (simulated robot, gait, planner, viz)
  stairs goal 1.0 0.0   plan to (1.0, 0.0) and walk there, with progress
  stairs down           stop them
`stairs COMMAND --help` tells more about each command."""

# Built-in commands: runtime's own modules (entry points may add or replace commands).
BUILTIN_COMMANDS = {
    "up": "runtime.supervisor.commands",
    "ps": "runtime.supervisor.commands",
    "down": "runtime.supervisor.commands",
    "logs": "runtime.supervisor.commands",
}


class _Parser(argparse.ArgumentParser):
    """Argument parser whose errors are one line and exit with code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def plain_text(text: str) -> str:
    """Inline reStructuredText as a terminal shows it: ````x```` and ``:mod:`x``` become x."""
    text = re.sub(r":[a-z]+:`~?([^`]+)`", r"\1", text)
    return re.sub(r"``([^`]+)``", r"\1", text).replace("`", "")


def _command_modules() -> dict[str, str]:
    commands = dict(BUILTIN_COMMANDS)
    commands.update({ep.name: ep.value for ep in entry_points(group="stairs.commands")})
    return commands


def command_help(module: ModuleType, name: str) -> tuple[str, str | None]:
    """(one-line help, description) of command ``name`` served by ``module``."""
    own = getattr(module, "COMMAND_HELP", {}).get(name)
    if own is not None:
        help_line, description = own
    else:
        doc = (module.__doc__ or "").strip()
        first, _, rest = doc.partition("\n")
        help_line, description = plain_text(first), (plain_text(doc) if rest.strip() else None)
    # One style in `stairs --help`: lower-case start, no full stop (argparse's own lines).
    help_line = help_line.rstrip(".")
    if help_line[:1].isupper() and not help_line[1:2].isupper():
        help_line = help_line[0].lower() + help_line[1:]
    return help_line, description


def _wanted_command(argv: list[str] | None, known: dict[str, str]) -> str | None:
    """The subcommand named on the command line, if it is a known one."""
    words = sys.argv[1:] if argv is None else argv
    first = next((w for w in words if not w.startswith("-")), None)
    return first if first in known else None


def build_parser(argv: list[str] | None = None
                 ) -> tuple[argparse.ArgumentParser, dict[str, ModuleType]]:
    """Build the parser: every installed subcommand, or only the one ``argv`` names.

    Importing one command module instead of all of them keeps ``stairs ps``
    and ``stairs goal`` from loading the planner, pybullet and numba first.
    """
    parser = _Parser(prog="stairs", description=DESCRIPTION,
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser,
                                metavar="COMMAND")
    commands = _command_modules()
    wanted = _wanted_command(argv, commands)
    if wanted is not None:
        commands = {wanted: commands[wanted]}
    modules: dict[str, ModuleType] = {}
    for name, module_name in sorted(commands.items()):
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name and module_name.startswith(exc.name):
                continue  # command not built yet in this checkout
            raise
        help_line, description = command_help(module, name)
        command_parser = sub.add_parser(name, help=help_line, description=description,
                                        formatter_class=argparse.RawDescriptionHelpFormatter)
        module.add_arguments(command_parser, name)
        modules[name] = module
    return parser, modules


def main(argv: list[str] | None = None) -> int:
    """Run the `stairs` command line."""
    parser, modules = build_parser(argv)
    args = parser.parse_args(argv)
    try:
        return int(modules[args.command].run(args))
    except InputError as exc:
        print(f"stairs {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (FileNotFoundError, IsADirectoryError, PermissionError) as exc:
        print(f"stairs {args.command}: error: {exc.strerror}: {exc.filename}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
