"""The `stairs` console script: one entry point, subcommands from entry points.

Subcommands are discovered through the ``stairs.commands`` entry point group
(see pyproject.toml) so that runtime/ never names robot_sim/: the simulator's
commands (``sim``, ``scenario``, ``map``) plug in like any third-party one.
Each command module provides ``add_arguments(parser, name)`` and
``run(args) -> int``.

Exit codes: 0 success, 2 bad input (one line on stderr, no traceback), other
codes as each command documents (``plan``: 3 when no plan is found).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from importlib.metadata import entry_points
from types import ModuleType

from protocol.errors import InputError

EXIT_OK = 0
EXIT_BAD_INPUT = 2


class _Parser(argparse.ArgumentParser):
    """Argument parser whose errors are one line and exit with code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def _command_modules() -> dict[str, str]:
    return {ep.name: ep.value for ep in entry_points(group="stairs.commands")}


def build_parser() -> tuple[argparse.ArgumentParser, dict[str, ModuleType]]:
    """Build the parser with every installed subcommand."""
    parser = _Parser(prog="stairs", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    modules: dict[str, ModuleType] = {}
    for name, module_name in sorted(_command_modules().items()):
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name and module_name.startswith(exc.name):
                continue  # command not built yet in this checkout
            raise
        command_parser = sub.add_parser(name, help=(module.__doc__ or "").split("\n")[0])
        module.add_arguments(command_parser, name)
        modules[name] = module
    return parser, modules


def main(argv: list[str] | None = None) -> int:
    """Run the `stairs` command line."""
    parser, modules = build_parser()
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
