"""``stairs up``, ``stairs ps``, ``stairs down``, ``stairs logs``: the stack from its unit files.

``up`` reads ``stairs.target`` and the services it wants from
``config/systemd/`` (plus drop-ins, and any ``--units`` folder searched
first), starts the supervisor in the background and waits until every unit
sent READY=1. ``ps`` shows each unit's state, ``logs NAME`` its output,
``down`` stops everything. Exit codes: 0 done, 1 a unit failed or did not get
ready in time, 2 bad input (a unit file the supervisor cannot use), 3 ``ps``:
the stack is down.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from protocol.errors import InputError
from runtime.supervisor.__main__ import EXIT_ALREADY_RUNNING
from runtime.supervisor.processes import group_members, has_variable, signal_group, signal_process
from runtime.supervisor.state import (
    STATE_DIR_ENV,
    StateDir,
    default_state_dir,
    read_pid,
    read_state,
    supervisor_running,
)
from runtime.supervisor.units import ServiceUnit, load_target

ROOT = Path(__file__).resolve().parents[2]  # the checkout: what /opt/stairs stands for
UNITS_DIR = ROOT / "config" / "systemd"
DEFAULT_TARGET = "stairs.target"
EXIT_UNIT_FAILED = 1
EXIT_DOWN = 3  # `ps` when nothing runs (systemctl is-active says 3 for inactive)
DOWN_MARGIN_S = 3.0  # [s] beyond the longest TimeoutStopSec before `down` kills outright
POLL_S = 0.1  # [s]

COMMAND_HELP = {
    "up": ("start the daemons from config/systemd/ (stairs.target) and wait until ready",
           "Start the supervisor in the background: it runs every service stairs.target\n"
           "wants, from the unit files in config/systemd/ (ExecStart, Environment,\n"
           "WorkingDirectory, Restart, WatchdogSec, drop-ins NAME.d/*.conf), as systemd\n"
           "would, and restarts them on failure. Waits until each sent READY=1.\n"
           "Running it again while the stack is up starts nothing."),
    "ps": ("show each daemon's state, pid, uptime, restarts and status line",
           "The units of the running stack as the supervisor sees them. Exit 3 when the\n"
           "stack is down."),
    "down": ("stop every daemon (SIGTERM, SIGKILL after TimeoutStopSec) and the supervisor",
             "Stop the stack started by `stairs up`, within the units' TimeoutStopSec."),
    "logs": ("print a daemon's log (stdout and stderr, with the supervisor's lines)",
             "The log of one unit: NAME is its unit name (stairs-gait.service), its short\n"
             "name (gait) or 'supervisor'."),
}


def add_arguments(parser: argparse.ArgumentParser, name: str) -> None:
    """Arguments of ``stairs up``/``ps``/``down``/``logs``."""
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    if name == "logs":
        parser.add_argument("unit", metavar="NAME", help="gait, stairs-gait.service, supervisor")
        parser.add_argument("-n", "--lines", type=int, default=50,
                            help="print the last N lines (0: all)")
        parser.add_argument("-f", "--follow", action="store_true",
                            help="keep printing new lines until Ctrl-C")
    if name == "up":
        parser.add_argument("--target", default=DEFAULT_TARGET, help="target unit to start")
        parser.add_argument("--units", action="append", default=[], type=Path, metavar="DIR",
                            help="also read units and drop-ins from DIR, before "
                                 "config/systemd/ (repeatable; the first DIR wins)")
        parser.add_argument("--timeout", type=float, default=None,
                            help="wait at most this long for READY [s] (default: the units' "
                                 "TimeoutStartSec)")
        parser.add_argument("--no-block", action="store_true",
                            help="return once the supervisor is started")
    if name == "down":
        parser.add_argument("--timeout", type=float, default=None,
                            help="kill outright after this long [s] (default: the units' "
                                 "TimeoutStopSec + 3 s)")
    if name == "ps":
        parser.add_argument("--json", action="store_true", help="print the state as JSON")
    parser.add_argument("--state-dir", type=Path, default=None, metavar="DIR",
                        help=f"supervisor state and logs (default: ${STATE_DIR_ENV}, else "
                             f"out/stack in the checkout)")


def _state(args: argparse.Namespace) -> StateDir:
    return StateDir(args.state_dir) if args.state_dir is not None else default_state_dir(ROOT)


def format_duration(seconds: float) -> str:
    """``42.1s``, ``3m04s``, ``2h05m``."""
    if seconds < 60:
        return f"{seconds:.1f}s"
    if seconds < 3600:
        return f"{int(seconds // 60)}m{int(seconds % 60):02d}s"
    return f"{int(seconds // 3600)}h{int(seconds % 3600 // 60):02d}m"


def format_units(data: dict[str, Any], now_wall: float, width: int | None) -> list[str]:
    """The ``stairs ps`` table of a state.json document."""
    rows = [("UNIT", "STATE", "PID", "SINCE", "READY", "RESTARTS", "STATUS")]
    for unit in data.get("units", []):
        state = f"{unit['active']} ({unit['sub']})"
        if unit["active"] == "failed" and unit.get("result"):
            state += f" {unit['result']}"
        ready = unit.get("ready_s")
        rows.append((unit["name"], state, str(unit["pid"] or "-"),
                     format_duration(max(0.0, now_wall - unit["since"])),
                     "-" if ready is None else f"{ready:.1f}s", str(unit["restarts"]),
                     unit.get("status") or (unit.get("last_exit") or "")))
    widths = [max(len(row[i]) for row in rows) for i in range(6)]
    lines = []
    for row in rows:
        line = "  ".join(cell.ljust(widths[i]) for i, cell in enumerate(row[:6])) + "  " + row[6]
        lines.append(line[:width] if width else line.rstrip())
    return lines


def _terminal_width() -> int | None:
    return shutil.get_terminal_size().columns if sys.stdout.isatty() else None


def _print_table(state: StateDir) -> None:
    data = read_state(state)
    if data is not None:
        for line in format_units(data, time.time(), _terminal_width()):
            print(line)


def _tail(path: Path, lines: int) -> list[str]:
    try:
        text = path.read_text(errors="replace").splitlines()
    except OSError:
        return []
    return text[-lines:] if lines > 0 else text


def _load(args: argparse.Namespace) -> list[ServiceUnit]:
    target, services = load_target(args.target, [*args.units, UNITS_DIR], ROOT)
    for warning in [*target.warnings, *(w for s in services for w in s.warnings)]:
        print(f"stairs up: warning: {warning}", file=sys.stderr)
    return services


# --- up -----------------------------------------------------------------------------------

def _run_up(args: argparse.Namespace) -> int:
    started = time.monotonic()
    services = _load(args)  # a unit that cannot be used: exit 2 before anything starts
    state = _state(args)
    if supervisor_running(state):
        print(f"stack already up (supervisor pid {read_pid(state)}, {state.path}): "
              f"nothing started")
        _print_table(state)
        return 0
    orphans = _kill_leftovers(read_state(state))
    if orphans:
        print(f"killed what a supervisor that died left running: {', '.join(orphans)}")
    state.path.mkdir(parents=True, exist_ok=True)
    state.state_file.unlink(missing_ok=True)
    argv = [sys.executable, "-m", "runtime.supervisor", "--state-dir", str(state.path),
            "--target", args.target, "--root", str(ROOT)]
    for folder in [*args.units, UNITS_DIR]:
        argv += ["--units", str(folder.resolve())]
    with open(state.supervisor_log, "ab") as supervisor_log:
        proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=supervisor_log,
                                stderr=subprocess.STDOUT, start_new_session=True, cwd=ROOT)
    print(f"supervisor pid {proc.pid} ({state.path}): starting "
          f"{', '.join(s.name for s in services)}")
    if args.no_block:
        return 0
    timeout = args.timeout
    if timeout is None:
        timeout = max(s.start_timeout_s for s in services) + max(s.restart_s for s in services)
        timeout = 120.0 if math.isinf(timeout) else timeout
    return _wait_ready(state, proc, started, timeout)


def _wait_ready(state: StateDir, proc: subprocess.Popen[bytes], started: float,
                timeout_s: float) -> int:
    """Follow state.json until every unit is active, one failed, or ``timeout_s`` [s]."""
    shown: dict[str, str] = {}
    deadline = started + timeout_s
    while time.monotonic() < deadline:
        code = proc.poll()
        if code is not None:
            if code == EXIT_ALREADY_RUNNING:
                print("stack already up (another `stairs up` started it): nothing started")
                return 0
            tail = " | ".join(_tail(state.supervisor_log, 3))
            print(f"stairs up: the supervisor exited with code {code}: {tail}",
                  file=sys.stderr)
            return EXIT_UNIT_FAILED
        data = read_state(state)
        units = data.get("units", []) if data is not None else []
        for unit in units:
            key = f"{unit['active']} ({unit['sub']})"
            if shown.get(unit["name"]) == key:
                continue
            shown[unit["name"]] = key
            if unit["active"] == "active":
                print(f"  {unit['name']:26s} active, ready in {unit['ready_s']:.1f} s", flush=True)
            elif unit["sub"] == "auto-restart":
                print(f"  {unit['name']:26s} exited ({unit['last_exit']}), restarting",
                      flush=True)
        failed = [u for u in units if u["active"] == "failed"]
        if failed:
            for unit in failed:
                print(f"stairs up: {unit['name']} failed ({unit['result']}, "
                      f"{unit['last_exit'] or 'no exit status'}); its last lines:",
                      file=sys.stderr)
                for line in _tail(state.unit_log(unit["name"]), 5):
                    print(f"    {line}", file=sys.stderr)
            print("the supervisor keeps running: `stairs ps`, `stairs logs NAME`, "
                  "`stairs down`", file=sys.stderr)
            return EXIT_UNIT_FAILED
        if units and all(u["active"] == "active" for u in units):
            print(f"stack up: {len(units)} units ready in {time.monotonic() - started:.1f} s",
                  flush=True)
            return 0
        time.sleep(POLL_S)
    data = read_state(state) or {}
    late = [u["name"] for u in data.get("units", []) if u["active"] != "active"]
    print(f"stairs up: not ready after {timeout_s:.0f} s: {', '.join(late) or '?'} "
          f"(the supervisor keeps trying: `stairs ps`, `stairs down`)", file=sys.stderr)
    return EXIT_UNIT_FAILED


# --- ps -----------------------------------------------------------------------------------

def _run_ps(args: argparse.Namespace) -> int:
    state = _state(args)
    if not supervisor_running(state):
        print(f"stack is down (no supervisor for {state.path})")
        orphans = sorted(_leftovers(read_state(state)))
        if orphans:
            print(f"but a supervisor that died left {', '.join(orphans)} running: "
                  f"`stairs down` stops them")
        return EXIT_DOWN
    data = read_state(state)
    if data is None:  # started a moment ago: no state written yet
        if args.json:
            print(json.dumps({"supervisor": {"pid": read_pid(state), "running": True},
                              "units": []}))
        else:
            print(f"supervisor pid {read_pid(state)} is starting (no state yet)")
        return 0
    if args.json:
        print(json.dumps(data, indent=1, sort_keys=True))
        return 0
    sup = data["supervisor"]
    print(f"{sup['target']}: supervisor pid {sup['pid']}, up "
          f"{format_duration(time.time() - sup['started'])}, state in {state.path}"
          + (" (stopping)" if sup.get("stopping") else ""))
    for line in format_units(data, time.time(), _terminal_width()):
        print(line)
    return 0


# --- down ---------------------------------------------------------------------------------

def _leftovers(data: dict[str, Any] | None) -> dict[str, list[int]]:
    """Processes of the recorded runs still alive (marked by their INVOCATION_ID)."""
    out: dict[str, list[int]] = {}
    for unit in (data or {}).get("units", []):
        pgid, invocation = unit.get("pgid"), unit.get("invocation_id")
        if not pgid or not invocation:
            continue
        pids = [p for p in group_members(pgid) if has_variable(p, f"INVOCATION_ID={invocation}")]
        if pids:
            out[unit["name"]] = pids
    return out


def _kill_leftovers(data: dict[str, Any] | None) -> list[str]:
    left = _leftovers(data)
    for pids in left.values():
        for pid in pids:
            signal_process(pid, int(signal.SIGKILL))
    return sorted(left)


def _run_down(args: argparse.Namespace) -> int:
    started = time.monotonic()
    state = _state(args)
    if not supervisor_running(state):
        killed = _kill_leftovers(read_state(state))
        if killed:
            print(f"no supervisor, but processes of {', '.join(killed)} were left: killed")
        else:
            print("stack is already down")
        return 0
    data = read_state(state)
    pid = read_pid(state)
    timeout = args.timeout
    if timeout is None:
        stops = [u.get("stop_timeout_s", 5.0) for u in (data or {}).get("units", [])]
        finite = [s for s in stops if math.isfinite(s)]
        timeout = (max(finite) if finite else 5.0) + DOWN_MARGIN_S
    if pid is not None:
        signal_process(pid, int(signal.SIGTERM))
    deadline = started + timeout
    while supervisor_running(state) and time.monotonic() < deadline:
        time.sleep(POLL_S)
    if supervisor_running(state):
        if pid is not None:
            signal_process(pid, int(signal.SIGKILL))
        for unit in (data or {}).get("units", []):
            if unit.get("pgid"):
                signal_group(unit["pgid"], int(signal.SIGKILL))
        print(f"stairs down: the supervisor did not stop within {timeout:.0f} s: killed it "
              f"and its units", file=sys.stderr)
        return EXIT_UNIT_FAILED
    killed = _kill_leftovers(data)
    final = read_state(state) or {}
    failed = [u["name"] for u in final.get("units", []) if u["active"] == "failed"]
    print(f"stack down in {time.monotonic() - started:.1f} s"
          + (f" ({', '.join(failed)} ended failed: `stairs logs NAME`)" if failed else "")
          + (f"; killed what {', '.join(killed)} left" if killed else ""))
    return 0


# --- logs ---------------------------------------------------------------------------------

def _unit_names(state: StateDir) -> list[str]:
    data = read_state(state)
    if data is not None:
        return [u["name"] for u in data.get("units", [])]
    try:
        _target, services = load_target(DEFAULT_TARGET, [UNITS_DIR], ROOT)
    except InputError:
        return []
    return [s.name for s in services]


def resolve_log(state: StateDir, name: str) -> Path:
    """The log file of ``name`` (unit name, short name or 'supervisor')."""
    if name == "supervisor":
        return state.supervisor_log
    names = _unit_names(state)
    for unit in names:
        short = unit.removesuffix(".service").removeprefix("stairs-")
        if name in (unit, unit.removesuffix(".service"), short):
            return state.unit_log(unit)
    shorts = ", ".join(u.removesuffix(".service").removeprefix("stairs-") for u in names)
    raise InputError(f"no unit {name!r} (units: {shorts}, or supervisor)", field="NAME")


def _run_logs(args: argparse.Namespace) -> int:
    state = _state(args)
    path = resolve_log(state, args.unit)
    if args.lines < 0:
        raise InputError(f"must be >= 0, got {args.lines}", field="--lines")
    if not path.exists() and not args.follow:
        print(f"no log yet for {args.unit} ({path})", file=sys.stderr)
        return 0
    for line in _tail(path, args.lines):
        print(line)
    if not args.follow:
        return 0
    sys.stdout.flush()
    return _follow(path)


def _follow(path: Path) -> int:
    """Print what is appended to ``path`` (reopened when a new ``stairs up`` rotates it)."""
    handle = None
    inode = None
    at_start = True  # the tail is printed: begin at the end of the file there is now
    try:
        while True:
            try:
                current = os.stat(path).st_ino
            except FileNotFoundError:
                current = None
            if current != inode:
                if handle is not None:
                    handle.close()
                handle = open(path, "rb") if current is not None else None
                if handle is not None and at_start:
                    handle.seek(0, os.SEEK_END)
                at_start = False
                inode = current
            chunk = handle.read() if handle is not None else b""
            if chunk:
                sys.stdout.write(chunk.decode(errors="replace"))
                sys.stdout.flush()
            else:
                time.sleep(0.2)
    except KeyboardInterrupt:
        return 0
    finally:
        if handle is not None:
            handle.close()


def run(args: argparse.Namespace) -> int:
    """Dispatch on the subcommand name."""
    return {"up": _run_up, "ps": _run_ps, "down": _run_down,
            "logs": _run_logs}[args.command](args)
