"""systemd unit files read as systemd reads them, into the settings the supervisor applies.

Syntax (systemd.syntax(7), systemd.unit(5); the lines and value types in
:mod:`runtime.supervisor.unit_syntax`): list settings accumulate and an
empty assignment resets them, drop-ins ``NAME.d/*.conf`` apply after the
unit file in the order of their file names (of two drop-ins with one file
name, the one in the earlier directory wins, as ``/etc`` wins over
``/usr/lib``). The checkout's units are written for ``/opt/stairs``
(README, "As systemd services"); :func:`load_unit` puts the checkout's own
path in its place, as the README's install step does with sed.

The supervisor applies: ``Type=`` (simple, exec, notify), ``ExecStart=``,
``Environment=``, ``EnvironmentFile=``, ``WorkingDirectory=``, ``Restart=``,
``RestartSec=``, ``WatchdogSec=``, ``WatchdogSignal=``, ``TimeoutStartSec=``,
``TimeoutStopSec=``, ``TimeoutSec=``, ``KillSignal=``, ``KillMode=``,
``SendSIGKILL=``, ``NotifyAccess=``, ``SuccessExitStatus=``, the scheduling
settings (``Nice=``, ``CPUWeight=``, ``CPUSchedulingPolicy=``,
``CPUSchedulingPriority=``, ``IOSchedulingClass=``, ``IOSchedulingPriority=``:
:mod:`runtime.supervisor.scheduling`), and in
``[Unit]`` ``Wants=``, ``Requires=``, ``After=``, ``Before=``,
``StartLimitIntervalSec=`` and ``StartLimitBurst=``. Settings that matter only
to a systemd host (``Documentation=``, ``PartOf=``, ``[Install]``, ordering
against units outside the set) are accepted silently; any other key is a
warning, as systemd warns of keys it does not know.

Everything here is pure except :func:`load_unit` and :func:`load_target`,
which read the files.
"""

from __future__ import annotations

import getpass
import math
import os
import re
import signal
import socket
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TypeVar

from runtime.supervisor.command_line import (
    exec_prefixes,
    expand_specifiers,
    parse_environment,
    split_words,
)
from runtime.supervisor.scheduling import ProcessScheduling, SchedulingError, parse_scheduling
from runtime.supervisor.unit_syntax import (
    Assignment,
    UnitError,
    parse_boolean,
    parse_signal,
    parse_timespan,
    parse_unit_text,
)

__all__ = ["Assignment", "ServiceUnit", "TargetUnit", "UnitError", "build_service",
           "build_target", "load_target", "load_unit", "parse_boolean", "parse_signal",
           "parse_timespan", "parse_unit_text", "resolve_executable", "start_order",
           "unit_files", "unit_specifiers"]

INSTALL_PREFIX = "/opt/stairs"  # where the shipped units expect the checkout
DEFAULT_TIMEOUT_S = 90.0  # [s] systemd's DefaultTimeoutStartSec/DefaultTimeoutStopSec
DEFAULT_RESTART_S = 0.1  # [s] systemd's RestartSec default
DEFAULT_START_LIMIT_INTERVAL_S = 10.0  # [s] DefaultStartLimitIntervalSec
DEFAULT_START_LIMIT_BURST = 5  # DefaultStartLimitBurst
FIXED_PATH = ("/usr/local/sbin", "/usr/local/bin", "/usr/sbin", "/usr/bin", "/sbin", "/bin")

RESTART_POLICIES = ("no", "on-success", "on-failure", "on-abnormal", "on-watchdog", "on-abort",
                    "always")
SUPPORTED_TYPES = ("simple", "exec", "notify", "idle")
KILL_MODES = ("control-group", "mixed", "process")  # "none" leaves processes: not here
NOTIFY_ACCESS = ("none", "main", "exec", "all")

SCHEDULING_KEYS = ("Nice", "CPUWeight", "CPUSchedulingPolicy", "CPUSchedulingPriority",
                   "IOSchedulingClass", "IOSchedulingPriority")  # runtime.supervisor.scheduling
T = TypeVar("T")

_LIST_KEYS = {("Unit", "Wants"), ("Unit", "Requires"), ("Unit", "After"), ("Unit", "Before"),
              ("Service", "Environment"), ("Service", "EnvironmentFile"),
              ("Service", "ExecStart"), ("Service", "SuccessExitStatus")}
_APPLIED = {
    "Unit": {"Description", "Wants", "Requires", "After", "Before", "StartLimitIntervalSec",
             "StartLimitBurst"},
    "Service": {"Type", "ExecStart", "Environment", "EnvironmentFile", "WorkingDirectory",
                "Restart", "RestartSec", "WatchdogSec", "WatchdogSignal", "TimeoutStartSec",
                "TimeoutStopSec", "TimeoutSec", "KillSignal", "KillMode", "SendSIGKILL",
                "NotifyAccess", "SuccessExitStatus", *SCHEDULING_KEYS},
    "Install": set(),
}
# Meaningful on a systemd host only: accepted without a warning.
_HOST_ONLY = {
    "Unit": {"Documentation", "PartOf", "BindsTo", "Conflicts", "Requisite", "Upholds",
             "DefaultDependencies", "StopWhenUnneeded", "RefuseManualStart",
             "RefuseManualStop", "AllowIsolate", "JobTimeoutSec"},
    "Service": set(),
    "Install": {"WantedBy", "RequiredBy", "Alias", "Also", "DefaultInstance"},
}


@dataclass(frozen=True)
class ServiceUnit:
    """A ``.service`` unit: what to run and how to supervise it."""

    name: str
    description: str
    sources: tuple[str, ...]
    type: str
    exec_words: tuple[str, ...]  # the command line's words; variables expand at start
    exec_prefixes: str  # "-": a failing exit code counts as success; ":": no variables
    environment: tuple[tuple[str, str], ...]
    environment_files: tuple[tuple[str, bool], ...]  # (path, optional "-")
    working_directory: str | None
    restart: str
    restart_s: float  # [s]
    watchdog_s: float  # [s] 0 = no watchdog
    watchdog_signal: int
    start_timeout_s: float  # [s] inf = none
    stop_timeout_s: float  # [s] inf = none
    kill_signal: int
    kill_mode: str
    send_sigkill: bool
    notify_access: str
    success_exit_codes: frozenset[int]
    success_signals: frozenset[int]
    start_limit_interval_s: float  # [s] 0 = no limit
    start_limit_burst: int
    after: tuple[str, ...]
    before: tuple[str, ...]
    warnings: tuple[str, ...] = ()
    scheduling: ProcessScheduling = ProcessScheduling()

    @property
    def short_name(self) -> str:
        """``stairs-gait.service`` -> ``gait``: the name the CLI also accepts."""
        stem = self.name.removesuffix(".service")
        return stem.removeprefix("stairs-")


@dataclass(frozen=True)
class TargetUnit:
    """A ``.target`` unit: the units it pulls in."""

    name: str
    description: str
    sources: tuple[str, ...]
    wants: tuple[str, ...]
    warnings: tuple[str, ...] = field(default=())


def _collect(assignments: Iterable[Assignment]) -> tuple[dict[tuple[str, str], list[Assignment]],
                                                         list[str]]:
    """Settings by (section, key): lists accumulate and reset on '', others keep the last."""
    settings: dict[tuple[str, str], list[Assignment]] = {}
    warnings: list[str] = []
    for a in assignments:
        where = (a.section, a.key)
        if a.section not in _APPLIED:
            warnings.append(f"{a.source}: unknown section [{a.section}], ignored")
            continue
        if a.key in _HOST_ONLY[a.section]:
            continue
        if a.key not in _APPLIED[a.section]:
            warnings.append(f"{a.source}: {a.section}.{a.key} is not applied by stairs' "
                            f"supervisor (systemd would), ignored")
            continue
        if where in _LIST_KEYS:
            if a.value == "":
                settings[where] = []
            else:
                settings.setdefault(where, []).append(a)
        else:
            settings[where] = [a]
    return settings, warnings


class _Reader:
    """Typed access to collected settings; errors name the file, line and key."""

    def __init__(self, settings: dict[tuple[str, str], list[Assignment]],
                 specifiers: Mapping[str, str], name: str) -> None:
        self.settings = settings
        self.specifiers = specifiers
        self.name = name

    def _error(self, a: Assignment, message: str) -> UnitError:
        return UnitError(message, source=a.source, field=f"{a.section}.{a.key}")

    def text(self, section: str, key: str, default: str) -> str:
        entries = self.settings.get((section, key))
        if not entries:
            return default
        a = entries[-1]
        try:
            return expand_specifiers(a.value, self.specifiers)
        except ValueError as exc:
            raise self._error(a, str(exc)) from None

    def texts(self, section: str, key: str) -> list[tuple[Assignment, str]]:
        out = []
        for a in self.settings.get((section, key), []):
            try:
                out.append((a, expand_specifiers(a.value, self.specifiers)))
            except ValueError as exc:
                raise self._error(a, str(exc)) from None
        return out

    def choice(self, section: str, key: str, default: str, choices: Sequence[str]) -> str:
        value = self.text(section, key, default)
        if value not in choices:
            a = self.settings[(section, key)][-1]
            raise self._error(a, f"{value!r} is not one of {', '.join(choices)}")
        return value

    def _parsed(self, section: str, key: str, default: T, parse: Callable[[str], T]) -> T:
        """The last assignment's value through ``parse``; its ValueError names file and key."""
        entries = self.settings.get((section, key))
        if not entries:
            return default
        try:
            return parse(entries[-1].value)
        except ValueError as exc:
            raise self._error(entries[-1], str(exc)) from None

    def timespan(self, section: str, key: str, default: float) -> float:
        return self._parsed(section, key, default, parse_timespan)

    def signal(self, section: str, key: str, default: int) -> int:
        return self._parsed(section, key, default, parse_signal)

    def boolean(self, section: str, key: str, default: bool) -> bool:
        return self._parsed(section, key, default, parse_boolean)

    def integer(self, section: str, key: str, default: int) -> int:
        entries = self.settings.get((section, key))
        if not entries:
            return default
        value = entries[-1].value
        if not value.isdigit():
            raise self._error(entries[-1], f"not a non-negative integer: {value!r}")
        return int(value)

    def names(self, section: str, key: str) -> tuple[str, ...]:
        return tuple(n for _a, text in self.texts(section, key) for n in text.split())


def unit_specifiers(name: str) -> dict[str, str]:
    """The ``%`` specifiers of unit ``name`` (systemd.unit(5), "Specifiers")."""
    stem, _dot, _suffix = name.rpartition(".")
    prefix, _at, instance = stem.partition("@")
    return {
        "n": name, "N": stem, "p": prefix, "i": instance, "I": instance,
        "t": os.environ.get("XDG_RUNTIME_DIR") or "/run",
        "h": os.path.expanduser("~"), "u": getpass.getuser(), "H": socket.gethostname(),
    }


def build_service(name: str, assignments: Sequence[Assignment], sources: Sequence[str],
                  specifiers: Mapping[str, str] | None = None) -> ServiceUnit:
    """Interpret a service's assignments (unit file then drop-ins) into its settings."""
    settings, warnings = _collect(assignments)
    r = _Reader(settings, specifiers if specifiers is not None else unit_specifiers(name), name)
    unit_source = sources[0] if sources else name
    service_type = r.text("Service", "Type", "simple")
    if service_type not in SUPPORTED_TYPES:
        a = settings[("Service", "Type")][-1]
        raise r._error(a, f"Type={service_type} is not supported by stairs' supervisor "
                          f"(supported: {', '.join(SUPPORTED_TYPES)}); run it under systemd")
    commands = r.texts("Service", "ExecStart")
    if not commands:
        raise UnitError("no ExecStart= (what would it run?)", source=unit_source,
                        field="Service.ExecStart")
    if len(commands) > 1:
        raise r._error(commands[1][0], "more than one ExecStart= (only Type=oneshot may have "
                                       "several; an empty ExecStart= in a drop-in resets it)")
    command_assignment, command_text = commands[0]
    try:
        words = split_words(command_text)
    except ValueError as exc:
        raise r._error(command_assignment, str(exc)) from None
    if not words:
        raise r._error(command_assignment, "empty command line")
    prefixes, executable = exec_prefixes(words[0])
    if "@" in prefixes:
        raise r._error(command_assignment, "the @ prefix (argv[0] of its own) is not supported")
    if not executable or ("/" in executable and not executable.startswith("/")):
        raise r._error(command_assignment,
                       f"the executable must be an absolute path or a plain name, "
                       f"got {executable!r}")
    words = [executable, *words[1:]]

    environment: list[tuple[str, str]] = []
    for a, text in r.texts("Service", "Environment"):
        try:
            environment.extend(parse_environment(text))
        except ValueError as exc:
            raise r._error(a, str(exc)) from None
    environment_files = []
    for a, text in r.texts("Service", "EnvironmentFile"):
        optional = text.startswith("-")
        path = text[1:] if optional else text
        if not path.startswith("/"):
            raise r._error(a, f"EnvironmentFile= must be an absolute path, got {path!r}")
        environment_files.append((path, optional))
    working_directory: str | None = r.text("Service", "WorkingDirectory", "") or None
    if working_directory is not None:
        bare = working_directory.removeprefix("-")
        if bare != "~" and not bare.startswith("/"):
            a = settings[("Service", "WorkingDirectory")][-1]
            raise r._error(a, f"WorkingDirectory= must be an absolute path or ~, got {bare!r}")

    timeout_both = r.timespan("Service", "TimeoutSec", DEFAULT_TIMEOUT_S)
    success_codes: set[int] = {0}
    success_signals = {int(signal.SIGHUP), int(signal.SIGINT), int(signal.SIGTERM),
                       int(signal.SIGPIPE)}
    for a, text in r.texts("Service", "SuccessExitStatus"):
        for word in text.split():
            if word.isdigit() and int(word) < 256:
                success_codes.add(int(word))
                continue
            try:
                success_signals.add(parse_signal(word))
            except ValueError:
                raise r._error(a, f"not an exit code or signal: {word!r}") from None
    watchdog_s = r.timespan("Service", "WatchdogSec", 0.0)
    try:
        scheduling = parse_scheduling({key: r.text("Service", key, "") for key in SCHEDULING_KEYS})
    except SchedulingError as exc:
        raise r._error(settings[("Service", exc.key)][-1], str(exc)) from None
    return ServiceUnit(
        name=name,
        description=r.text("Unit", "Description", name),
        sources=tuple(sources),
        type=service_type,
        exec_words=tuple(words),
        exec_prefixes=prefixes,
        environment=tuple(environment),
        environment_files=tuple(environment_files),
        working_directory=working_directory,
        restart=r.choice("Service", "Restart", "no", RESTART_POLICIES),
        restart_s=r.timespan("Service", "RestartSec", DEFAULT_RESTART_S),
        watchdog_s=0.0 if math.isinf(watchdog_s) else watchdog_s,
        watchdog_signal=r.signal("Service", "WatchdogSignal", int(signal.SIGABRT)),
        start_timeout_s=r.timespan("Service", "TimeoutStartSec", timeout_both) or math.inf,
        stop_timeout_s=r.timespan("Service", "TimeoutStopSec", timeout_both) or math.inf,
        kill_signal=r.signal("Service", "KillSignal", int(signal.SIGTERM)),
        kill_mode=r.choice("Service", "KillMode", "control-group", KILL_MODES),
        send_sigkill=r.boolean("Service", "SendSIGKILL", True),
        notify_access=r.choice("Service", "NotifyAccess",
                               "main" if service_type == "notify" else "none", NOTIFY_ACCESS),
        success_exit_codes=frozenset(success_codes),
        success_signals=frozenset(success_signals),
        start_limit_interval_s=r.timespan("Unit", "StartLimitIntervalSec",
                                          DEFAULT_START_LIMIT_INTERVAL_S),
        start_limit_burst=r.integer("Unit", "StartLimitBurst", DEFAULT_START_LIMIT_BURST),
        after=r.names("Unit", "After"),
        before=r.names("Unit", "Before"),
        warnings=tuple(warnings),
        scheduling=scheduling,
    )


def build_target(name: str, assignments: Sequence[Assignment], sources: Sequence[str],
                 specifiers: Mapping[str, str] | None = None) -> TargetUnit:
    """Interpret a target's assignments: its description and the units it pulls in."""
    settings, warnings = _collect(assignments)
    r = _Reader(settings, specifiers if specifiers is not None else unit_specifiers(name), name)
    wants = r.names("Unit", "Wants") + r.names("Unit", "Requires")
    return TargetUnit(name=name, description=r.text("Unit", "Description", name),
                      sources=tuple(sources), wants=tuple(dict.fromkeys(wants)),
                      warnings=tuple(warnings))


def start_order(units: Sequence[ServiceUnit]) -> list[list[ServiceUnit]]:
    """Waves of units to start: each wave only after the one before is up (``After=``/``Before=``).

    Ordering against units outside ``units`` (``network-online.target``) is
    ignored, as it is satisfied on a host without systemd.
    """
    names = {u.name for u in units}
    preds: dict[str, set[str]] = {u.name: {n for n in u.after if n in names} for u in units}
    for u in units:
        for later in u.before:
            if later in names:
                preds[later].add(u.name)
    waves: list[list[ServiceUnit]] = []
    placed: set[str] = set()
    while len(placed) < len(units):
        wave = [u for u in units if u.name not in placed and preds[u.name] <= placed]
        if not wave:
            cycle = sorted(names - placed)
            raise UnitError(f"ordering cycle between {', '.join(cycle)}", field="Unit.After")
        waves.append(wave)
        placed.update(u.name for u in wave)
    return waves


# --- files --------------------------------------------------------------------------------

def _read(path: Path, root: Path | None) -> str:
    try:
        text = path.read_text()
    except OSError as exc:
        raise UnitError(f"cannot read ({exc.strerror})", source=str(path)) from None
    if root is not None and str(root) != INSTALL_PREFIX:
        text = text.replace(INSTALL_PREFIX, str(root))
    return text


def unit_files(name: str, search_path: Sequence[Path]) -> list[Path]:
    """The unit file (first directory that has it) followed by its drop-ins, in order."""
    main = next((d / name for d in search_path if (d / name).is_file()), None)
    if main is None:
        raise UnitError(f"no unit {name} in {', '.join(str(d) for d in search_path)}",
                        source=name)
    drop_ins: dict[str, Path] = {}
    for d in search_path:
        folder = d / f"{name}.d"
        if folder.is_dir():
            for conf in sorted(folder.glob("*.conf")):
                drop_ins.setdefault(conf.name, conf)
    return [main, *(drop_ins[k] for k in sorted(drop_ins))]


def load_unit(name: str, search_path: Sequence[Path],
              root: Path | None = None) -> ServiceUnit | TargetUnit:
    """Read unit ``name`` and its drop-ins from ``search_path``; ``/opt/stairs`` -> ``root``."""
    if not re.fullmatch(r"[A-Za-z0-9:_.\\@-]+\.(service|target)", name):
        raise UnitError("not a .service or .target unit name", source=name)
    files = unit_files(name, search_path)
    assignments: list[Assignment] = []
    for path in files:
        assignments.extend(parse_unit_text(_read(path, root), str(path)))
    sources = [str(p) for p in files]
    if name.endswith(".target"):
        return build_target(name, assignments, sources)
    return build_service(name, assignments, sources)


def load_target(name: str, search_path: Sequence[Path],
                root: Path | None = None) -> tuple[TargetUnit, list[ServiceUnit]]:
    """A target and the services it wants (each loaded, a target within is an error)."""
    target = load_unit(name, search_path, root)
    if not isinstance(target, TargetUnit):
        raise UnitError("not a .target", source=name)
    services = []
    for wanted in target.wants:
        unit = load_unit(wanted, search_path, root)
        if not isinstance(unit, ServiceUnit):
            raise UnitError(f"wants {wanted}: nested targets are not supported",
                            source=target.sources[0], field="Unit.Wants")
        services.append(unit)
    return target, services


def resolve_executable(executable: str) -> str:
    """A plain executable name looked up in systemd's fixed search path."""
    if executable.startswith("/"):
        return executable
    for folder in FIXED_PATH:
        candidate = os.path.join(folder, executable)
        if os.access(candidate, os.X_OK):
            return candidate
    return executable  # the start fails with "not found", as under systemd (status 203/EXEC)
