"""Error types shared by every contract the project reads (DESIGN 4).

Each carries the name of the offending field so that a command line tool can
print a one-line error naming the problem (exit code 2) without a traceback.
"""

from __future__ import annotations


class InputError(ValueError):
    """Bad input from outside the program: a file, a message, a command line.

    Attributes:
        field: Dotted name of the offending field ("" when not applicable).
        source: Where the input came from (file path, key expression, ...).
    """

    def __init__(self, message: str, *, field: str = "", source: str = "") -> None:
        self.field = field
        self.source = source
        self.detail = message  # the message without the source and field prefixes
        prefix = f"{source}: " if source else ""
        where = f"{field}: " if field else ""
        super().__init__(f"{prefix}{where}{message}")


class ProtocolError(InputError):
    """A message that cannot be encoded or decoded (wrong version, type, shape, ...)."""


class VersionError(ProtocolError):
    """A message of another protocol major version."""


class ScenarioError(InputError):
    """A scenario file (DESIGN 4.2) that cannot be used."""


class MapFileError(InputError):
    """An elevation map file (DESIGN 4.1) that cannot be used."""


class ConfigError(InputError):
    """A daemon configuration (TOML or --set) that cannot be used."""
