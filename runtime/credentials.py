"""Making an installation's bus credentials: a CA; per identity a certificate, key and password.

``python -m runtime.credentials DIR`` writes, for each identity (by default the
daemons ``planner``, ``gait``, ``sim``, ``viz`` and the client ``operator``):

- ``NAME.credentials``: its ``NAME:PASSWORD`` line (Zenoh user/password);
- ``NAME.pem`` and ``NAME.key``: its TLS certificate, common name ``NAME``, signed by
  the installation's CA, and its private key (EC P-256);

and once for all: ``users`` (every ``NAME:PASSWORD`` line: what a listener
accepts), ``ca.pem`` (the CA certificate every peer trusts) and ``ca.key`` (the
CA's key: keep it off the robot; it is needed only to add identities later).

The secured Zenoh configs (``config/zenoh/secure-*.json5``) name each peer by
its certificate's common name (``cert_common_names`` in the access rules): with
mutual TLS both ends of a link learn who the other is, whichever opened it,
while a user name is known only to the listener (``runtime.access``).
``runtime.access`` finds ``NAME.pem``, ``NAME.key`` and ``ca.pem`` beside
``NAME.credentials``.

A certificate is valid for the addresses given with ``--address`` (default
127.0.0.1; on two hosts give every host's address): the peer that opens a link
checks that the listener's certificate names the address it dialled.

Run again on the same folder, it reuses the CA and adds the identities not there
yet (their lines are appended to ``users``). An identity that exists already, a
bad name, or a missing ``openssl`` is a one-line error (exit 2) and nothing is
written. Everything is made with the ``openssl`` command line tool.
"""

from __future__ import annotations

import argparse
import ipaddress
import os
import re
import secrets
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

from runtime.access import CredentialsError, parse_credential_lines

DEFAULT_IDENTITIES = ("planner", "gait", "sim", "viz", "operator")
DEFAULT_ADDRESSES = ("127.0.0.1",)
DEFAULT_DAYS = 825  # [days] validity of each certificate (and of a new CA)
CA_SUBJECT = "/CN=stairs bus CA"
IDENTITY_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{0,62}")  # a file name, a user, a CN
OPENSSL_TIMEOUT_S = 30.0  # [s] one openssl call (an EC key takes milliseconds)
PASSWORD_BYTES = 24  # random bytes of a password (48 hex digits)
EC_KEY = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"]


def identity_files(folder: Path, name: str) -> dict[str, Path]:
    """The files of identity ``name`` in ``folder``: credentials, certificate, key."""
    return {"credentials": folder / f"{name}.credentials", "certificate": folder / f"{name}.pem",
            "private_key": folder / f"{name}.key"}


def subject_alt_names(addresses: Sequence[str]) -> str:
    """The ``subjectAltName`` value naming ``addresses`` (IP addresses or host names).

    Raises:
        CredentialsError: No address, or one that is neither an IP address nor a host name.
    """
    if not addresses:
        raise CredentialsError("give at least one address", field="--address")
    names = []
    for address in addresses:
        try:
            names.append(f"IP:{ipaddress.ip_address(address)}")
        except ValueError:
            if not re.fullmatch(r"[A-Za-z0-9]([A-Za-z0-9.-]{0,252})", address):
                raise CredentialsError(f"{address!r} is neither an IP address nor a host name",
                                       field="--address") from None
            names.append(f"DNS:{address}")
    return ",".join(names)


def _openssl(openssl: str, args: Sequence[str], cwd: Path) -> None:
    try:
        subprocess.run([openssl, *args], cwd=cwd, check=True, capture_output=True,
                       timeout=OPENSSL_TIMEOUT_S)
    except subprocess.CalledProcessError as exc:
        last = (exc.stderr or b"").decode(errors="replace").strip().splitlines()
        raise CredentialsError(f"openssl {args[0]} failed: {last[-1] if last else exc}",
                               source=str(cwd)) from None
    except subprocess.TimeoutExpired:
        raise CredentialsError(f"openssl {args[0]} took over {OPENSSL_TIMEOUT_S:.0f} s",
                               source=str(cwd)) from None


def make_credentials(folder: str | os.PathLike[str],
                     identities: Sequence[str] = DEFAULT_IDENTITIES,
                     addresses: Sequence[str] = DEFAULT_ADDRESSES, *, days: int = DEFAULT_DAYS,
                     openssl: str = "openssl") -> dict[str, Path]:
    """Make the credentials of ``identities`` in ``folder`` (see the module's docstring).

    Everything is made in a temporary folder inside ``folder`` first and moved into
    place at the end, so a failure leaves ``folder`` as it was.

    Returns:
        ``{"users": path, "ca": path, NAME: NAME.credentials, ...}``.

    Raises:
        CredentialsError: A bad identity name or address, an identity that exists
            already, a CA certificate without its key, no ``openssl``, or openssl failing.
    """
    target = Path(folder)
    names = list(identities)
    if not names:
        raise CredentialsError("give at least one identity", field="identities")
    for name in names:
        if not IDENTITY_NAME.fullmatch(name):
            raise CredentialsError(f"{name!r} is not an identity name (letters, digits, _ "
                                   "and -, at most 63)", field="identities")
    if len(set(names)) != len(names):
        raise CredentialsError("an identity is named twice", field="identities")
    if days < 1:
        raise CredentialsError(f"must be at least 1, got {days}", field="--days")
    san = subject_alt_names(addresses)
    if shutil.which(openssl) is None:
        raise CredentialsError(f"the {openssl} command line tool is not installed")
    for name in names:
        for path in identity_files(target, name).values():
            if path.exists():
                raise CredentialsError(f"identity {name!r} exists already", source=str(path))
    ca_pem, ca_key, users = target / "ca.pem", target / "ca.key", target / "users"
    if ca_pem.exists() != ca_key.exists():
        raise CredentialsError("a CA certificate needs its key beside it (ca.pem, ca.key)",
                               source=str(target))
    old_users = users.read_text() if users.exists() else ""
    taken = {entry.user for entry in parse_credential_lines(old_users, str(users))}
    if taken & set(names):
        raise CredentialsError(f"already in the users file: {sorted(taken & set(names))}",
                               source=str(users))

    old_umask = os.umask(0o077)  # every file (and a new folder) readable by its owner only
    try:
        target.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(prefix=".credentials-", dir=target) as scratch:
            work = Path(scratch)
            if ca_pem.exists():
                shutil.copy(ca_pem, work / "ca.pem")
                shutil.copy(ca_key, work / "ca.key")
            else:
                _openssl(openssl, ["req", "-x509", *EC_KEY, "-days", str(days),
                                   "-keyout", "ca.key", "-out", "ca.pem", "-subj", CA_SUBJECT,
                                   "-addext", "basicConstraints=critical,CA:TRUE",
                                   "-addext", "keyUsage=critical,keyCertSign,cRLSign"], work)
            (work / "leaf.ext").write_text(
                f"subjectAltName={san}\nbasicConstraints=critical,CA:FALSE\n"
                "keyUsage=critical,digitalSignature\n"
                "extendedKeyUsage=serverAuth,clientAuth\n")  # each peer listens and dials
            lines = []
            for name in names:
                _openssl(openssl, ["req", *EC_KEY, "-keyout", f"{name}.key",
                                   "-out", f"{name}.csr", "-subj", f"/CN={name}"], work)
                _openssl(openssl, ["x509", "-req", "-in", f"{name}.csr", "-CA", "ca.pem",
                                   "-CAkey", "ca.key", "-set_serial",
                                   f"0x{secrets.token_hex(16)}", "-days", str(days),
                                   "-out", f"{name}.pem", "-extfile", "leaf.ext"], work)
                line = f"{name}:{secrets.token_hex(PASSWORD_BYTES)}"
                (work / f"{name}.credentials").write_text(line + "\n")
                lines.append(line)
            separator = "" if not old_users or old_users.endswith("\n") else "\n"
            (work / "users").write_text(old_users + separator + "".join(f"{x}\n" for x in lines))
            moves = [(work / f"{name}{suffix}", target / f"{name}{suffix}")
                     for name in names for suffix in (".credentials", ".pem", ".key")]
            moves += [(work / "users", users)]
            if not ca_pem.exists():
                moves += [(work / "ca.pem", ca_pem), (work / "ca.key", ca_key)]
            for source, destination in moves:
                os.replace(source, destination)
    finally:
        os.umask(old_umask)
    out = {"users": users, "ca": ca_pem}
    out.update({name: identity_files(target, name)["credentials"] for name in names})
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m runtime.credentials DIR [--identity NAME ...] [--address ADDR ...]``."""
    parser = argparse.ArgumentParser(
        prog="python -m runtime.credentials",
        description="Make the bus credentials of an installation: a CA, and per identity a "
                    "certificate (common name = the identity), a key and a password "
                    "(docs/reliability.md, 'Access control').")
    parser.add_argument("folder", help="where to write them (e.g. /etc/stairs/zenoh)")
    parser.add_argument("--identity", action="append", default=None, metavar="NAME",
                        help="an identity to make (repeat; default: "
                             + ", ".join(DEFAULT_IDENTITIES) + ")")
    parser.add_argument("--address", action="append", default=None, metavar="ADDR",
                        help="an address the daemons listen on, named in every certificate "
                             "(repeat; default 127.0.0.1)")
    parser.add_argument("--days", type=int, default=DEFAULT_DAYS,
                        help=f"validity of the certificates [days] (default {DEFAULT_DAYS})")
    args = parser.parse_args(argv)
    try:
        made = make_credentials(args.folder, tuple(args.identity or DEFAULT_IDENTITIES),
                                tuple(args.address or DEFAULT_ADDRESSES), days=args.days)
    except CredentialsError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    names = [name for name in made if name not in ("users", "ca")]
    print(f"made {', '.join(names)} in {args.folder} (CA {made['ca']}, users {made['users']})")
    return 0


__all__ = ["DEFAULT_IDENTITIES", "identity_files", "main", "make_credentials",
           "subject_alt_names"]

if __name__ == "__main__":
    sys.exit(main())
