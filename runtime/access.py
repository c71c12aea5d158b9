"""Who may say what on the bus: identities by certificate and password, and the links they open.

The secured Zenoh configs (``config/zenoh/secure-*.json5``) carry the access
rules (``access_control``, default deny: each identity may publish only its own
keys). What they cannot carry is a daemon's own secrets: its password comes from
the file named by its ``[bus] credentials`` (one ``user:password`` line), the
passwords it accepts from the file named by ``[bus] users`` (``user:password``
lines, Zenoh's ``dictionary_file``), and its TLS certificate, key and the CA it
trusts from ``NAME.pem``, ``NAME.key`` and ``ca.pem`` beside ``NAME.credentials``
(or ``[bus] certificate``, ``private_key``, ``root_ca``). The repository ships
none of them; ``python -m runtime.credentials DIR`` makes them.

Why certificates: a Zenoh user/password handshake authenticates the *opener* of
a link to the *listener*, never the reverse, so on the links a daemon opens
itself (the gait's to the simulator, over which the robot's state comes) a user
name rule can name no one. Mutual TLS tells both ends who the other is, by the
common name of its certificate, whichever opened the link; the access rules name
their subjects by ``cert_common_names``. A peer with a TLS identity speaks TLS
on every link: its ``tcp/HOST:PORT`` endpoints are listened on and dialled as
``tls/HOST:PORT`` (a plain link would carry no name, and every rule tied to an
identity would refuse what comes over it). The password stays a second factor:
a listener refuses an opener whose password is wrong even with a good certificate.

Each secured config still names, per identity, the endpoints that identity opens
(``metadata.stairs.opens``: across the cable only the PC dials, see
docs/reliability.md, "The link cut"); gossip is off so no other link forms.

A command line tool with no ``[bus]`` table (``stairs goal``, ``stairs status``)
takes its credentials file from ``$STAIRS_ZENOH_CREDENTIALS`` (and its certificate
from beside it).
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
    return os.path.join(base_dir, path) if path and base_dir and not os.path.isabs(path) else path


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


@dataclass(frozen=True)
class TlsFiles:
    """One identity's mutual-TLS files.

    Attributes:
        certificate: Its certificate (PEM; the common name is the identity).
        private_key: The certificate's private key (PEM).
        root_ca: The CA certificate it trusts its peers' certificates by (PEM).
    """

    certificate: str
    private_key: str
    root_ca: str


@dataclass(frozen=True)
class Identity:
    """Who a session is on the bus.

    Attributes:
        credentials: Its user name and password.
        tls: Its certificate files (None: a password only, plain TCP links).
    """

    credentials: Credentials
    tls: TlsFiles | None

    @property
    def user(self) -> str:
        """The identity's name (its user name; its certificate's common name too)."""
        return self.credentials.user


def tls_files_of(credentials_path: str, *, certificate: str = "", private_key: str = "",
                 root_ca: str = "") -> TlsFiles | None:
    """The TLS files of the identity whose credentials file is ``credentials_path``.

    A file given explicitly is used as it is; one not given is looked for beside the
    credentials file, as ``runtime.credentials`` writes them (``NAME.pem``,
    ``NAME.key``, ``ca.pem`` for ``NAME.credentials``).

    Returns:
        The three files, or None when none was given and none lies beside the
        credentials (an identity with a password only).

    Raises:
        CredentialsError: A file given that does not exist, or only some of the three.
    """
    folder = os.path.dirname(credentials_path)
    stem = os.path.splitext(os.path.basename(credentials_path))[0]
    beside = {"certificate": os.path.join(folder, f"{stem}.pem"),
              "private_key": os.path.join(folder, f"{stem}.key"),
              "root_ca": os.path.join(folder, "ca.pem")}
    given = {"certificate": certificate, "private_key": private_key, "root_ca": root_ca}
    for name, path in given.items():
        if path and not os.path.isfile(path):
            raise CredentialsError("no such file", field=f"bus.{name}", source=path)
    chosen = {name: given[name] or (beside[name] if os.path.isfile(beside[name]) else "")
              for name in given}
    if not any(chosen.values()):
        return None
    missing = [name for name, path in chosen.items() if not path]
    if missing:
        raise CredentialsError(
            f"TLS needs a certificate, its key and the CA: no {beside[missing[0]]} "
            f"(python -m runtime.credentials makes them)", field=f"bus.{missing[0]}",
            source=credentials_path)
    return TlsFiles(**{name: os.path.abspath(path) for name, path in chosen.items()})


def requires_mutual_tls(config: Any) -> bool:
    """Whether a Zenoh config asks for mutual TLS (``transport/link/tls/enable_mtls``)."""
    try:
        return json.loads(config.get_json("transport/link/tls/enable_mtls")) is True
    except Exception:  # the key is absent
        return False


def tls_endpoint(endpoint: str) -> str:
    """``endpoint`` as a TLS endpoint: ``tcp/HOST:PORT`` -> ``tls/HOST:PORT``.

    Raises:
        CredentialsError: An endpoint of another protocol than tcp or tls (a link
            that carries no certificate: no rule could name the peer on it).
    """
    protocol, slash, address = endpoint.partition("/")
    if protocol == "tls":
        return endpoint
    if protocol == "tcp" and slash:
        return f"tls/{address}"
    raise CredentialsError(f"{endpoint!r}: a TLS identity links over tls/ (or tcp/, taken "
                           "as tls/) only", field="bus.endpoints")


def _as_tls(value: Any, path: str) -> Any:
    """An endpoints value of a Zenoh config (a list, or a list per mode) made TLS."""
    if isinstance(value, list) and all(isinstance(e, str) for e in value):
        return [tls_endpoint(e) for e in value]
    if isinstance(value, dict):  # Zenoh's default: {"router": [...], "peer": [...]}
        return {mode: _as_tls(endpoints, path) for mode, endpoints in value.items()}
    raise CredentialsError("expected a list of endpoints", field=path)


def apply_identity(config: Any, *, credentials: str, users: str, certificate: str = "",
                   private_key: str = "", root_ca: str = "",
                   base_dir: str = "") -> Identity | None:
    """Give a Zenoh config its identity: password, certificate, accepted users, links it opens.

    Args:
        config: A ``zenoh.Config`` (changed in place).
        credentials: This session's credentials file ('' = ``$STAIRS_ZENOH_CREDENTIALS``,
            and none when that is unset too).
        users: The users file a listener checks openers against ('' = the config's own
            ``transport/auth/usrpwd/dictionary_file``, if any).
        certificate: Its TLS certificate ('' = beside the credentials file, see
            :func:`tls_files_of`).
        private_key: The certificate's key ('' = beside the credentials file).
        root_ca: The CA it trusts peers by ('' = ``ca.pem`` beside the credentials file).
        base_dir: Folder relative paths are relative to (the daemon config's).

    With a certificate, the session's TLS is mutual (it presents its certificate
    when it dials too). The endpoints the identity opens (``metadata.stairs.opens``)
    replace the config's connect list; a caller's own connect endpoints, inserted
    afterwards, replace them in turn; :func:`use_tls_links` then makes every
    endpoint TLS.

    Returns:
        The identity used, or None when the session has none.

    Raises:
        CredentialsError: A named file is missing, unreadable or malformed, or the
            config asks for mutual TLS and the identity has no certificate.
    """
    path = credentials or os.environ.get(CREDENTIALS_ENV, "")
    path = _resolve(path, base_dir if credentials else "") if path else ""
    secret = read_credentials(path) if path else None
    if users:
        users_path = os.path.abspath(_resolve(users, base_dir))
        read_users(users_path)  # a malformed file is an error here, not a silent refusal later
        config.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(users_path))
    if secret is None:
        if requires_mutual_tls(config):
            raise CredentialsError("the Zenoh config's links are mutual TLS: name this "
                                   "daemon's credentials file", field="bus.credentials")
        return None
    tls = tls_files_of(path, certificate=_resolve(certificate, base_dir),
                       private_key=_resolve(private_key, base_dir),
                       root_ca=_resolve(root_ca, base_dir))
    if tls is None and requires_mutual_tls(config):
        raise CredentialsError(
            f"the Zenoh config's links are mutual TLS: {secret.user}.pem, {secret.user}.key "
            "and ca.pem belong beside the credentials (python -m runtime.credentials)",
            field="bus.certificate", source=path)
    config.insert_json5("transport/auth/usrpwd/user", json.dumps(secret.user))
    config.insert_json5("transport/auth/usrpwd/password", json.dumps(secret.password))
    if tls is not None:
        for key, value in (("root_ca_certificate", tls.root_ca),
                           ("listen_certificate", tls.certificate),
                           ("listen_private_key", tls.private_key),
                           ("connect_certificate", tls.certificate),
                           ("connect_private_key", tls.private_key)):
            config.insert_json5(f"transport/link/tls/{key}", json.dumps(value))
        config.insert_json5("transport/link/tls/enable_mtls", "true")
    opens = opens_of(config, secret.user)
    if opens is not None:
        config.insert_json5("connect/endpoints", json.dumps(opens))
    return Identity(credentials=secret, tls=tls)


def use_tls_links(config: Any, identity: Identity | None) -> None:
    """Make every listen and connect endpoint of an identity with a certificate TLS.

    Called once the endpoints are final (after the caller's own ``listen`` and
    ``connect``); a session without a certificate is left as it is.

    Raises:
        CredentialsError: An endpoint that cannot be TLS (see :func:`tls_endpoint`).
    """
    if identity is None or identity.tls is None:
        return
    for path in ("listen/endpoints", "connect/endpoints"):
        try:
            value = json.loads(config.get_json(path))
        except Exception:  # not set at all
            continue
        config.insert_json5(path, json.dumps(_as_tls(value, path)))


__all__ = ["CREDENTIALS_ENV", "Credentials", "CredentialsError", "Identity", "TlsFiles",
           "apply_identity", "opens_of", "parse_credential_lines", "read_credentials",
           "read_users", "requires_mutual_tls", "tls_endpoint", "tls_files_of", "use_tls_links"]
