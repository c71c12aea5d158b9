"""Who may say what on the bus: Zenoh user/password identities and the links they open.

The secured Zenoh configs (``config/zenoh/secure-*.json5``) carry the access
rules (``access_control``, default deny: each identity may publish only its own
keys). What they cannot carry is a daemon's own password: that comes from the
file named by its ``[bus] credentials`` (one ``user:password`` line), and the
passwords it accepts from the file named by ``[bus] users`` (``user:password``
lines, Zenoh's ``dictionary_file``). The repository ships neither; README,
"Securing the bus", says how to make them.

A Zenoh user/password handshake authenticates the *opener* of a link to the
*listener*, never the reverse: the listener knows who connected, the opener
only where it connected to. So the direction of each link is part of the
security design, and a secured config names, per identity, the endpoints that
identity opens (``metadata.stairs.opens``): a daemon listens for the peers whose
messages it must attribute (the gait for the planner's plans and the clients'
cancels, the simulator for the gait's joint commands, the planner for the
clients' goals) and opens the links to the peers it takes state from.

A command line tool with no ``[bus]`` table (``stairs goal``, ``stairs status``)
takes its credentials file from ``$STAIRS_ZENOH_CREDENTIALS``.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from typing import Any

from protocol.errors import ConfigError

CREDENTIALS_ENV = "STAIRS_ZENOH_CREDENTIALS"  # credentials file of a tool without [bus]
OPENS_PATH = ("stairs", "opens")  # in the config's metadata: per identity, the endpoints it opens
MAX_CREDENTIALS_BYTES = 64 * 1024  # [bytes] a users file is a few lines


class CredentialsError(ConfigError):
    """A credentials or users file that cannot be used (names the file)."""


@dataclass(frozen=True)
class Credentials:
    """One Zenoh user/password identity.

    Attributes:
        user: The user name: the identity the access rules name (``planner``, ``gait``, ...).
        password: Its password.
    """

    user: str
    password: str

    def __repr__(self) -> str:  # never print a password into a log
        return f"Credentials(user={self.user!r}, password=***)"


def parse_credential_lines(text: str, source: str) -> list[Credentials]:
    """Parse ``user:password`` lines (blank lines and ``#`` comments skipped).

    Raises:
        CredentialsError: A line without ``:``, an empty user or password, a user
            name with spaces or a colon, or a user listed twice.
    """
    out: list[Credentials] = []
    seen: set[str] = set()
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        user, colon, password = line.partition(":")
        where = f"line {number}"
        if not colon or not user or not password:
            raise CredentialsError("expected user:password", field=where, source=source)
        if any(c.isspace() for c in user):
            raise CredentialsError(f"user name {user!r} has white space", field=where,
                                   source=source)
        if user in seen:
            raise CredentialsError(f"user {user!r} listed twice", field=where, source=source)
        seen.add(user)
        out.append(Credentials(user=user, password=password))
    return out


def _read_text(path: str) -> str:
    try:
        with open(path, "rb") as handle:
            data = handle.read(MAX_CREDENTIALS_BYTES + 1)
    except FileNotFoundError:
        raise CredentialsError("no such file", source=path) from None
    except OSError as exc:
        raise CredentialsError(f"cannot read ({exc.strerror})", source=path) from None
    if len(data) > MAX_CREDENTIALS_BYTES:
        raise CredentialsError(f"larger than {MAX_CREDENTIALS_BYTES} bytes", source=path)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise CredentialsError("not UTF-8 text", source=path) from None


def read_credentials(path: str) -> Credentials:
    """Read a daemon's own credentials file: exactly one ``user:password`` line."""
    entries = parse_credential_lines(_read_text(path), path)
    if len(entries) != 1:
        raise CredentialsError(f"expected one user:password line, found {len(entries)}",
                               source=path)
    return entries[0]


def read_users(path: str) -> list[Credentials]:
    """Read a users file (the identities a listener accepts); at least one line."""
    entries = parse_credential_lines(_read_text(path), path)
    if not entries:
        raise CredentialsError("lists no user:password line", source=path)
    return entries


def _resolve(path: str, base_dir: str) -> str:
    return os.path.join(base_dir, path) if base_dir and not os.path.isabs(path) else path


def opens_of(config: Any, user: str) -> list[str] | None:
    """The endpoints ``user`` opens according to a secured config (None: not listed)."""
    try:
        table = json.loads(config.get_json("metadata"))
    except Exception:  # no metadata at all
        return None
    for name in OPENS_PATH:  # zenoh's get_json does not descend into metadata
        table = table.get(name) if isinstance(table, dict) else None
    if not isinstance(table, dict) or user not in table:
        return None
    endpoints = table[user]
    if not isinstance(endpoints, list) or not all(isinstance(e, str) for e in endpoints):
        raise ConfigError(f"metadata.stairs.opens.{user} must be a list of endpoints",
                          field="bus.zenoh_config")
    return list(endpoints)


def apply_identity(config: Any, *, credentials: str, users: str,
                   base_dir: str = "") -> Credentials | None:
    """Give a Zenoh config its identity: user/password, accepted users, links it opens.

    Args:
        config: A ``zenoh.Config`` (changed in place).
        credentials: This session's credentials file ('' = ``$STAIRS_ZENOH_CREDENTIALS``,
            and none when that is unset too).
        users: The users file a listener checks openers against ('' = the config's own
            ``transport/auth/usrpwd/dictionary_file``, if any).
        base_dir: Folder relative paths are relative to (the daemon config's).

    The endpoints the identity opens (``metadata.stairs.opens``) replace the
    config's connect list; a caller's own connect endpoints, inserted afterwards,
    replace them in turn.

    Returns:
        The identity used, or None when the session has none.

    Raises:
        CredentialsError: A named file is missing, unreadable or malformed.
    """
    path = credentials or os.environ.get(CREDENTIALS_ENV, "")
    identity = read_credentials(_resolve(path, base_dir if credentials else "")) if path else None
    if users:
        users_path = os.path.abspath(_resolve(users, base_dir))
        read_users(users_path)  # a malformed file is an error here, not a silent refusal later
        config.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(users_path))
    if identity is not None:
        config.insert_json5("transport/auth/usrpwd/user", json.dumps(identity.user))
        config.insert_json5("transport/auth/usrpwd/password", json.dumps(identity.password))
        opens = opens_of(config, identity.user)
        if opens is not None:
            config.insert_json5("connect/endpoints", json.dumps(opens))
    return identity


__all__ = ["CREDENTIALS_ENV", "Credentials", "CredentialsError", "apply_identity", "opens_of",
           "parse_credential_lines", "read_credentials", "read_users"]
