"""The supervisor: a target's services run and watched as systemd runs them, without systemd.

One process (started in the background by ``stairs up``) owns the units:

- **start**: each unit's ``ExecStart=`` in its ``WorkingDirectory=`` with its
  ``Environment=`` on top of the supervisor's own environment, stdout and
  stderr appended to its log, in a process group of its own (its "cgroup");
  units ordered by ``After=`` start once the ones before them are up.
- **READY**: a ``Type=notify`` unit is *activating* until its main process
  sends ``READY=1`` to ``$NOTIFY_SOCKET`` (``TimeoutStartSec=``: stopped,
  result *timeout*); ``STATUS=`` lines are kept for ``stairs ps``.
- **watchdog**: from READY on, ``WATCHDOG=1`` must come within
  ``WatchdogSec=`` (the unit gets ``WATCHDOG_USEC``); when it does not, the
  unit gets ``WatchdogSignal=`` (SIGABRT), result *watchdog*.
- **restart**: a run that ends is judged by :mod:`runtime.supervisor.restart`
  (``Restart=``, ``RestartSec=``, ``StartLimitBurst=`` starts within
  ``StartLimitIntervalSec=``).
- **stop** (SIGTERM or SIGINT to the supervisor, as ``stairs down`` sends):
  ``KillSignal=`` to every unit, ``SIGKILL`` to what is left after
  ``TimeoutStopSec=``, then the supervisor exits.

Every change is written to ``state.json`` in the state directory
(:mod:`runtime.supervisor.state`) for ``stairs ps`` and ``stairs up``.
"""

from __future__ import annotations

import logging
import os
import select
import signal
import subprocess
import time
import uuid
from collections.abc import Callable, Sequence
from pathlib import Path
from types import FrameType

from runtime.supervisor.command_line import expand_variables, parse_environment_file
from runtime.supervisor.notify import Notification, NotifySocket
from runtime.supervisor.processes import (
    group_members,
    signal_group,
    signal_name,
    signal_process,
)
from runtime.supervisor.restart import Result, StartLimit, describe_exit, exit_result, needs_restart
from runtime.supervisor.scheduling import wrap_command
from runtime.supervisor.state import StateDir, write_json_atomic
from runtime.supervisor.unit_run import UnitRun
from runtime.supervisor.units import ServiceUnit, TargetUnit, resolve_executable, start_order

log = logging.getLogger("supervisor")

LOOP_PERIOD_S = 0.05  # [s] how often exits and deadlines are checked
KILLING = ("stop-sigterm", "stop-sigkill", "stop-watchdog", "stop-post")  # signalled, waiting
EXIT_CHDIR = 200  # systemd's exit status when WorkingDirectory= cannot be entered
EXIT_EXEC = 203  # systemd's exit status when the executable cannot be run


class StartFailure(RuntimeError):
    """A unit's process could not be started; carries systemd's exit status and result."""

    def __init__(self, message: str, exit_status: int | None, result: Result) -> None:
        self.exit_status = exit_status
        self.result = result
        super().__init__(message)


class Supervisor:
    """Runs a target's services until told to stop (see the module docstring)."""

    def __init__(self, target: TargetUnit, services: Sequence[ServiceUnit], state: StateDir,
                 *, clock: Callable[[], float] = time.monotonic) -> None:
        self.target = target
        self.state = state
        self.clock = clock
        self.waves = start_order(services)
        self.notify = NotifySocket(f"stairs-supervisor-{os.getpid()}-{uuid.uuid4().hex[:8]}")
        state.log_dir.mkdir(parents=True, exist_ok=True)
        self.units: dict[str, UnitRun] = {}
        for unit in services:
            path = state.unit_log(unit.name)
            if path.exists():
                os.replace(path, path.with_name(path.name + ".1"))  # one previous run kept
            self.units[unit.name] = UnitRun(
                unit=unit, log=open(path, "ab", buffering=0),  # closed in run()
                start_limit=StartLimit(unit.start_limit_interval_s, unit.start_limit_burst),
                watchdog_s=unit.watchdog_s)
        self.started_wall = time.time()
        self._next_wave = 0
        self._stop_signal: str | None = None
        self._stopping = False
        self._dirty = True

    # --- the loop -------------------------------------------------------------------------
    def _on_signal(self, signum: int, _frame: FrameType | None) -> None:
        self._stop_signal = signal.Signals(signum).name

    def run(self) -> int:
        """Start the units, supervise them until SIGTERM/SIGINT, stop them; exit code 0."""
        signal.signal(signal.SIGTERM, self._on_signal)
        signal.signal(signal.SIGINT, self._on_signal)
        signal.signal(signal.SIGHUP, signal.SIG_IGN)
        log.info("supervising %s: %s", self.target.name, ", ".join(self.units))
        try:
            while True:
                try:
                    readable, _, _ = select.select([self.notify], [], [], LOOP_PERIOD_S)
                except InterruptedError:
                    readable = []
                now = self.clock()
                if readable:
                    for message in self.notify.receive():
                        self._on_notification(message, now)
                if self._stop_signal is not None and not self._stopping:
                    log.info("%s: stopping %s", self._stop_signal, self.target.name)
                    self._stopping = True
                    self._dirty = True
                for run in self.units.values():
                    self._tick(run, now)
                if self._stopping:
                    self._advance_stop(now)
                    if not any(run.has_process for run in self.units.values()):
                        break
                else:
                    self._advance_start(now)
                if self._dirty:
                    self._write_state()
        finally:
            for run in self.units.values():
                self._hard_kill(run)
            self._write_state(final=True)
            for run in self.units.values():
                run.log.close()
            self.notify.close()
        log.info("stopped %s", self.target.name)
        return 0

    def _write_state(self, final: bool = False) -> None:
        self._dirty = False
        try:
            self._dump_state(final)
        except OSError as exc:  # a full disk must not take the daemons down with it
            log.error("cannot write %s: %s", self.state.state_file, exc)

    def _dump_state(self, final: bool) -> None:
        write_json_atomic(self.state.state_file, {
            "supervisor": {"pid": os.getpid(), "target": self.target.name,
                           "started": self.started_wall, "stopping": self._stopping,
                           "running": not final, "notify_socket": self.notify.address},
            "units": [run.snapshot() for run in self.units.values()],
        })

    def _unit_log(self, run: UnitRun, message: str) -> None:
        """A supervisor line in the unit's log, as systemd's own lines in its journal."""
        stamp = time.strftime("%H:%M:%S", time.localtime())
        millis = int((time.time() % 1) * 1000)
        line = f"{stamp}.{millis:03d} --      supervisor: {run.unit.name}: {message}\n"
        try:
            run.log.write(line.encode())
        except OSError:
            pass
        log.info("%s: %s", run.unit.name, message)
        self._dirty = True

    # --- start ----------------------------------------------------------------------------
    def _advance_start(self, now: float) -> None:
        while self._next_wave < len(self.waves):
            if self._next_wave > 0 and not all(
                    self.units[u.name].start_done for u in self.waves[self._next_wave - 1]):
                return
            for unit in self.waves[self._next_wave]:
                self._start(self.units[unit.name], now)
            self._next_wave += 1

    def _environment(self, run: UnitRun) -> tuple[dict[str, str], dict[str, str]]:
        """(the unit's own variables, the process' whole environment)."""
        own: dict[str, str] = dict(run.unit.environment)
        for path, optional in run.unit.environment_files:
            try:
                text = Path(path).read_text()
            except OSError as exc:
                if optional:
                    continue
                raise StartFailure(f"EnvironmentFile={path}: {exc.strerror}", None,
                                   Result.RESOURCES) from None
            try:
                own.update(parse_environment_file(text))
            except ValueError as exc:
                raise StartFailure(f"EnvironmentFile={path}: {exc}", None,
                                   Result.RESOURCES) from None
        env = dict(os.environ)
        env.update(own)
        run.invocation_id = uuid.uuid4().hex
        env["INVOCATION_ID"] = run.invocation_id
        for name in ("NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID", "LISTEN_FDS",
                     "LISTEN_PID"):
            env.pop(name, None)  # the supervisor's own, if it runs under a supervisor itself
        if run.unit.notify_access != "none":
            env["NOTIFY_SOCKET"] = self.notify.address
        if run.watchdog_s > 0:
            env["WATCHDOG_USEC"] = str(int(run.watchdog_s * 1e6))
        return own, env

    def _working_directory(self, run: UnitRun) -> str | None:
        wd = run.unit.working_directory
        if wd is None:
            return None
        optional = wd.startswith("-")
        wd = os.path.expanduser(wd.removeprefix("-"))
        if not os.path.isdir(wd):
            if optional:
                return None
            raise StartFailure(f"WorkingDirectory={wd}: no such directory", EXIT_CHDIR,
                               Result.EXIT_CODE)
        return wd

    def _start(self, run: UnitRun, now: float) -> None:
        run.restart_at = None
        if not run.start_limit.allow(now):
            run.result = Result.START_LIMIT_HIT
            run.set_state("failed", "failed")
            run.start_done = True
            self._unit_log(run, f"start request repeated too quickly (more than "
                                f"{run.unit.start_limit_burst} starts within "
                                f"{run.unit.start_limit_interval_s:g} s): failed")
            return
        if run.starts > 0:
            run.restarts += 1
        run.starts += 1
        run.result = None
        run.status = ""
        run.ready_s = None
        try:
            own, env = self._environment(run)
            cwd = self._working_directory(run)
            words = list(run.unit.exec_words)
            argv = words if ":" in run.unit.exec_prefixes else expand_variables(words, own)
            argv[0] = resolve_executable(argv[0])
            self._unit_log(run, f"starting: {' '.join(argv)}")
            try:
                proc = subprocess.Popen(wrap_command(run.unit.scheduling, argv), cwd=cwd,
                                        env=env, stdin=subprocess.DEVNULL, stdout=run.log,
                                        stderr=subprocess.STDOUT, start_new_session=True,
                                        close_fds=True)
            except OSError as exc:
                raise StartFailure(f"cannot run {argv[0]}: {exc.strerror}", EXIT_EXEC,
                                   Result.EXIT_CODE) from None
        except StartFailure as failure:
            run.result = failure.result
            run.last_exit = "" if failure.exit_status is None else f"status={failure.exit_status}"
            self._unit_log(run, f"failed to start: {failure}")
            self._finished(run, now)
            return
        run.proc, run.pid, run.pgid = proc, proc.pid, proc.pid
        run.started_at = now
        run.watchdog_deadline = None
        run.kill_deadline = None
        if run.unit.type == "notify":
            run.set_state("activating", "start")
            run.start_deadline = now + run.unit.start_timeout_s
        else:
            run.set_state("active", "running")
            run.start_deadline = None
            run.start_done = True
            run.ready_s = 0.0
            self._arm_watchdog(run, now)
        self._unit_log(run, f"started, main pid {proc.pid}")

    def _arm_watchdog(self, run: UnitRun, now: float) -> None:
        run.watchdog_deadline = now + run.watchdog_s if run.watchdog_s > 0 else None

    # --- notifications --------------------------------------------------------------------
    def _sender(self, message: Notification) -> UnitRun | None:
        if message.pid is None:
            return None
        for run in self.units.values():
            access = run.unit.notify_access
            if access in ("main", "exec") and run.pid == message.pid and run.proc is not None:
                return run
            if access == "all" and run.pgid is not None and message.pid in (
                    run.pid, *group_members(run.pgid)):
                return run
        return None

    def _on_notification(self, message: Notification, now: float) -> None:
        run = self._sender(message)
        if run is None:
            log.debug("notification from pid %s (no unit's main process) dropped: %s",
                      message.pid, message.fields)
            return
        fields = message.fields
        if "STATUS" in fields and fields["STATUS"] != run.status:
            run.status = fields["STATUS"]
            self._dirty = True
        if fields.get("READY") == "1" and run.sub == "start":
            run.ready_s = now - run.started_at
            run.start_deadline = None
            run.set_state("active", "running")
            run.start_done = True
            self._arm_watchdog(run, now)
            self._unit_log(run, f"ready after {run.ready_s:.2f} s")
        if "WATCHDOG_USEC" in fields and fields["WATCHDOG_USEC"].isdigit():
            run.watchdog_s = int(fields["WATCHDOG_USEC"]) / 1e6
            if run.sub == "running":
                self._arm_watchdog(run, now)
        if fields.get("WATCHDOG") == "1" and run.sub == "running":
            self._arm_watchdog(run, now)
        elif fields.get("WATCHDOG") == "trigger" and run.sub == "running":
            self._watchdog_expired(run, now, "watchdog triggered by the service")
        if "EXTEND_TIMEOUT_USEC" in fields and fields["EXTEND_TIMEOUT_USEC"].isdigit():
            extended = now + int(fields["EXTEND_TIMEOUT_USEC"]) / 1e6
            if run.start_deadline is not None:
                run.start_deadline = max(run.start_deadline, extended)
            if run.kill_deadline is not None:
                run.kill_deadline = max(run.kill_deadline, extended)
        if fields.get("STOPPING") == "1" and run.sub in ("start", "running"):
            run.set_state("deactivating", "stop")
            self._dirty = True

    # --- deadlines and exits --------------------------------------------------------------
    def _tick(self, run: UnitRun, now: float) -> None:
        if run.proc is not None:
            code = run.proc.poll()
            if code is not None:
                self._main_exited(run, code, now)
        if run.sub == "start" and run.start_deadline is not None and now > run.start_deadline:
            run.result = Result.TIMEOUT
            self._unit_log(run, f"no READY=1 within TimeoutStartSec="
                                f"{run.unit.start_timeout_s:g}s: stopping it")
            self._begin_kill(run, run.unit.kill_signal, "stop-sigterm", now)
        if (run.sub == "running" and run.watchdog_deadline is not None
                and now > run.watchdog_deadline):
            self._watchdog_expired(run, now, f"watchdog timeout (limit {run.watchdog_s:g}s)")
        if run.kill_deadline is not None and now > run.kill_deadline:
            if run.sub != "stop-sigkill" and run.unit.send_sigkill:
                self._unit_log(run, f"still running after TimeoutStopSec="
                                    f"{run.unit.stop_timeout_s:g}s: SIGKILL")
                self._begin_kill(run, int(signal.SIGKILL), "stop-sigkill", now)
                if run.result is None:
                    run.result = Result.TIMEOUT
            else:
                # systemd's "Processes still around after SIGKILL. Ignoring.": the unit ends.
                self._unit_log(run, "processes still around after the stop timeout: "
                                    "left behind")
                if run.result is None:
                    run.result = Result.TIMEOUT
                run.proc = None
                self._group_gone(run, now)
        if run.proc is None and run.sub.startswith("stop") and run.pgid is not None \
                and not group_members(run.pgid):
            self._group_gone(run, now)
        if run.sub == "auto-restart" and run.restart_at is not None and now >= run.restart_at \
                and not self._stopping:
            self._start(run, now)

    def _watchdog_expired(self, run: UnitRun, now: float, why: str) -> None:
        run.result = Result.WATCHDOG
        self._unit_log(run, f"{why}: {signal_name(run.unit.watchdog_signal)}")
        self._begin_kill(run, run.unit.watchdog_signal, "stop-watchdog", now)

    def _begin_kill(self, run: UnitRun, signum: int, sub: str, now: float) -> None:
        """Signal the unit as its ``KillMode=`` says and wait up to ``TimeoutStopSec=``."""
        if run.pgid is not None:
            whole_group = run.unit.kill_mode == "control-group" or (
                run.unit.kill_mode == "mixed" and signum == signal.SIGKILL)
            if whole_group:
                signal_group(run.pgid, signum)
            elif run.proc is not None and run.pid is not None:
                signal_process(run.pid, signum)
        run.set_state("deactivating", sub)
        run.kill_deadline = now + run.unit.stop_timeout_s
        self._dirty = True

    def _main_exited(self, run: UnitRun, code: int, now: float) -> None:
        run.proc = None
        run.last_exit = describe_exit(code)
        if run.result is None:
            if run.sub == "start" and code == 0 and not run.stop_requested:
                run.result = Result.PROTOCOL  # exited "successfully" without ever being READY
            else:
                run.result = exit_result(run.unit, code)
        self._unit_log(run, f"main process {run.pid} exited, {run.last_exit} "
                            f"(result {run.result.value})")
        if not run.start_done:
            run.start_done = True
        residue = run.pgid is not None and run.unit.kill_mode != "process" \
            and bool(group_members(run.pgid))
        if residue:
            if not run.sub.startswith("stop"):
                # The rest of the unit goes with its main process (KillMode=control-group).
                assert run.pgid is not None
                signal_group(run.pgid, run.unit.kill_signal)
                run.set_state("deactivating", "stop-post")
                run.kill_deadline = now + run.unit.stop_timeout_s
        else:
            self._group_gone(run, now)

    def _group_gone(self, run: UnitRun, now: float) -> None:
        run.kill_deadline = None
        run.watchdog_deadline = None
        run.start_deadline = None
        if run.proc is not None:
            return  # the main process is still there (KillMode=process); its exit decides
        run.pid = None
        self._finished(run, now)

    def _finished(self, run: UnitRun, now: float) -> None:
        """The run is over and its processes are gone: restart, or rest in a final state."""
        run.pgid = None
        run.start_done = True
        result = run.result if run.result is not None else Result.SUCCESS
        if run.stop_requested or self._stopping:
            run.set_state("inactive" if result == Result.SUCCESS else "failed",
                          "dead" if result == Result.SUCCESS else "failed")
        elif needs_restart(run.unit.restart, result):
            run.restart_at = now + run.unit.restart_s
            run.set_state("activating", "auto-restart")
            self._unit_log(run, f"Restart={run.unit.restart}: restarting in "
                                f"{run.unit.restart_s:g} s")
        elif result == Result.SUCCESS:
            run.set_state("inactive", "dead")
        else:
            run.set_state("failed", "failed")
        self._dirty = True

    # --- stop -----------------------------------------------------------------------------
    def _advance_stop(self, now: float) -> None:
        """Stop waves in reverse start order, each once every later wave is down."""
        for wave in reversed(self.waves):
            runs = [self.units[u.name] for u in wave]
            for run in runs:
                if run.stop_requested:
                    continue
                run.stop_requested = True
                if run.sub == "auto-restart":
                    run.restart_at = None
                    run.set_state("inactive", "dead")
                elif run.proc is not None and run.sub not in KILLING:
                    self._unit_log(run, f"stopping ({signal_name(run.unit.kill_signal)})")
                    self._begin_kill(run, run.unit.kill_signal, "stop-sigterm", now)
            if any(run.has_process for run in runs):
                return

    def _hard_kill(self, run: UnitRun) -> None:
        """On the way out whatever happened: no process of a unit outlives the supervisor."""
        if run.pgid is not None and group_members(run.pgid):
            signal_group(run.pgid, int(signal.SIGKILL))
        if run.proc is not None:
            if run.proc.poll() is None:
                run.proc.kill()
            try:
                run.proc.wait(5.0)
            except subprocess.TimeoutExpired:
                pass
            run.proc = None
