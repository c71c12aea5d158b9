"""Unit files read as systemd reads them, and systemd's restart rules (no processes)."""

import math
import signal
from pathlib import Path

import pytest

from runtime.supervisor.command_line import (
    expand_specifiers,
    expand_variables,
    parse_environment,
    parse_environment_file,
    split_words,
)
from runtime.supervisor.restart import Result, StartLimit, exit_result, needs_restart
from runtime.supervisor.units import (
    UnitError,
    build_service,
    load_target,
    load_unit,
    parse_timespan,
    parse_unit_text,
    start_order,
)

ROOT = Path(__file__).resolve().parents[2]
UNITS = ROOT / "config" / "systemd"


def service(text: str, name: str = "demo.service"):
    return build_service(name, parse_unit_text(text, name), [name])


def test_the_shipped_target_starts_four_daemons_as_their_unit_files_say():
    target, services = load_target("stairs.target", [UNITS], ROOT)
    assert [s.name for s in services] == ["stairs-planner.service", "stairs-gait.service",
                                          "stairs-sim.service", "stairs-viz.service"]
    for unit in services:
        assert unit.type == "notify" and unit.notify_access == "main"
        assert unit.watchdog_s == 5.0 and unit.restart == "on-failure"
        # the planner is READY after its kernels compile (up to 105 s cold on a loaded PC)
        start_timeout_s = 180.0 if unit.name == "stairs-planner.service" else 60.0
        assert unit.restart_s == 1.0 and unit.start_timeout_s == start_timeout_s
        assert unit.stop_timeout_s == 5.0 and unit.kill_signal == signal.SIGTERM
        assert unit.working_directory == str(ROOT)  # /opt/stairs stands for the checkout
        assert unit.exec_words[0] == str(ROOT / ".venv" / "bin" / "stairs")
        assert ("PYTHONUNBUFFERED", "1") in unit.environment
        assert unit.warnings == ()
        config = unit.exec_words[unit.exec_words.index("--config") + 1]
        assert Path(config).is_file()
        # No drop-in: $STAIRS_ARGS is unset and adds no argument.
        assert expand_variables(list(unit.exec_words), dict(unit.environment))[-1] == config
    assert target.wants == tuple(s.name for s in services)
    # The simulator stops its render worker itself: SIGTERM to it alone.
    assert {u.short_name: u.kill_mode for u in services} == {
        "planner": "control-group", "gait": "control-group", "sim": "mixed",
        "viz": "control-group"}


def test_words_quotes_escapes_and_variables_follow_systemd():
    assert split_words(r'''/bin/echo a "b c" 'd "e"' f\ g "h\tx" mid"dle q"uote''') == [
        "/bin/echo", "a", "b c", 'd "e"', "f g", "h\tx", "middle quote"]
    assert split_words(r'"\x41\101\u00e9"') == ["AAé"]
    env = {"ARGS": "--set a=1  --set b=2", "ONE": "x y"}
    words = split_words("/bin/run $ARGS ${ONE} pre${ONE}post $NOPE $$ARGS")
    assert expand_variables(words, env) == [
        "/bin/run", "--set", "a=1", "--set", "b=2", "x y", "prex ypost", "$ARGS"]
    with pytest.raises(ValueError, match="unterminated"):
        split_words('/bin/run "open')
    assert expand_specifiers("%n %N %p %%", {"n": "a.service", "N": "a", "p": "a"}) == \
        "a.service a a %"
    with pytest.raises(ValueError, match="specifier %Z"):
        expand_specifiers("%Z", {"n": "a"})


def test_environment_assignments_and_files():
    assert parse_environment('A=1 "B=two words" C=$HOME \'D=x"y\'') == [
        ("A", "1"), ("B", "two words"), ("C", "$HOME"), ("D", 'x"y')]
    with pytest.raises(ValueError, match="NAME=VALUE"):
        parse_environment("1A=x")
    assert parse_environment_file("# comment\nA=1\nexport B=\"two words\"\n; x\n\n") == [
        ("A", "1"), ("B", "two words")]


def test_syntax_continuations_lists_resets_and_warnings():
    unit = service("""
[Unit]
Description=demo
StartLimitBurst=3
[Service]
Type=notify
ExecStart=/bin/sleep \\
    # a comment inside a continuation is skipped
    100
Environment=A=1 B=2
Environment=
Environment=C=3
Environment="D=4 5"
User=nobody
""")
    assert unit.exec_words == ("/bin/sleep", "100")
    assert unit.environment == (("C", "3"), ("D", "4 5"))
    assert unit.start_limit_burst == 3
    assert len(unit.warnings) == 1 and "Service.User" in unit.warnings[0]
    assert unit.restart == "no" and unit.stop_timeout_s == 90.0  # systemd's defaults


@pytest.mark.parametrize(("text", "message", "where"), [
    ("[Service]\nType=forking\nExecStart=/bin/true\n", "Type=forking is not supported",
     "demo.service:2"),
    ("[Service]\nType=notify\n", "no ExecStart", "demo.service"),
    ("[Service]\nExecStart=/bin/a\nExecStart=/bin/b\n", "more than one ExecStart",
     "demo.service:3"),
    ("[Service]\nExecStart=bin/a\n", "absolute path", "demo.service:2"),
    ("[Service]\nExecStart=/bin/a\nRestart=sometimes\n", "'sometimes' is not one of",
     "demo.service:3"),
    ("[Service]\nExecStart=/bin/a\nWatchdogSec=soon\n", "not a time span", "demo.service:3"),
    ("[Service]\nExecStart=/bin/a\nKillSignal=SIGNOPE\n", "not a signal", "demo.service:3"),
    ("ExecStart=/bin/a\n", "outside of a section", "demo.service:1"),
])
def test_a_unit_the_supervisor_cannot_use_is_an_error_naming_file_line_and_key(
        text, message, where):
    with pytest.raises(UnitError, match=message) as error:
        service(text)
    assert str(error.value).startswith(where)
    assert "\n" not in str(error.value)


def test_drop_ins_override_in_file_name_order_and_the_first_folder_wins(tmp_path):
    etc, lib = tmp_path / "etc", tmp_path / "lib"
    for folder in (etc, lib):
        (folder / "demo.service.d").mkdir(parents=True)
    (lib / "demo.service").write_text("[Service]\nExecStart=/bin/sleep 1\nRestartSec=1s\n")
    (lib / "demo.service.d" / "10-lib.conf").write_text("[Service]\nRestartSec=2s\n")
    (lib / "demo.service.d" / "20-both.conf").write_text("[Service]\nRestartSec=3s\n")
    (etc / "demo.service.d" / "20-both.conf").write_text(
        "[Service]\nExecStart=\nExecStart=/bin/sleep 2\n")
    unit = load_unit("demo.service", [etc, lib])
    assert unit.exec_words == ("/bin/sleep", "2")  # an empty ExecStart= reset the list
    assert unit.restart_s == 2.0  # lib's 20-both.conf is hidden by etc's
    assert [Path(s).name for s in unit.sources] == ["demo.service", "10-lib.conf", "20-both.conf"]


def test_time_spans():
    assert parse_timespan("5s") == 5.0
    assert parse_timespan("1min 30s") == 90.0
    assert parse_timespan("500ms") == 0.5
    assert parse_timespan("2") == 2.0
    assert parse_timespan("1h2m") == 3720.0
    assert math.isinf(parse_timespan("infinity"))
    for bad in ("", "5 parsecs", "-1s"):
        with pytest.raises(ValueError):
            parse_timespan(bad)


def test_restart_rules_are_systemds():
    unit = service("[Service]\nExecStart=/bin/true\nSuccessExitStatus=3 SIGUSR1\n")
    assert exit_result(unit, 0) == Result.SUCCESS
    assert exit_result(unit, 3) == Result.SUCCESS
    assert exit_result(unit, 1) == Result.EXIT_CODE
    assert exit_result(unit, -signal.SIGTERM) == Result.SUCCESS  # a clean signal
    assert exit_result(unit, -signal.SIGUSR1) == Result.SUCCESS
    assert exit_result(unit, -signal.SIGKILL) == Result.SIGNAL
    assert exit_result(unit, -signal.SIGSEGV) == Result.CORE_DUMP
    # A daemon killed with SIGKILL, or crashing, restarts under on-failure; a clean stop does not.
    assert needs_restart("on-failure", Result.SIGNAL)
    assert needs_restart("on-failure", Result.WATCHDOG)
    assert needs_restart("on-failure", Result.EXIT_CODE)
    assert not needs_restart("on-failure", Result.SUCCESS)
    assert not needs_restart("on-abnormal", Result.EXIT_CODE)
    assert needs_restart("on-abnormal", Result.TIMEOUT)
    assert needs_restart("on-abort", Result.CORE_DUMP)
    assert not needs_restart("on-abort", Result.WATCHDOG)
    assert needs_restart("always", Result.SUCCESS)
    assert not needs_restart("always", Result.START_LIMIT_HIT)
    assert not needs_restart("no", Result.SIGNAL)
    ignoring = service("[Service]\nExecStart=-/bin/false\n")
    assert exit_result(ignoring, 1) == Result.SUCCESS  # the "-" prefix


def test_start_limit_counts_starts_within_the_interval():
    limit = StartLimit(interval_s=10.0, burst=3)
    assert [limit.allow(t) for t in (0.0, 1.0, 2.0, 3.0)] == [True, True, True, False]
    assert limit.allow(10.5)  # the first two starts are out of the window now
    assert StartLimit(0.0, 3).allow(0.0)


def test_start_order_follows_after_and_before_within_the_set():
    a = service("[Unit]\nAfter=network-online.target\n[Service]\nExecStart=/bin/a\n", "a.service")
    b = service("[Unit]\nAfter=a.service\n[Service]\nExecStart=/bin/b\n", "b.service")
    c = service("[Unit]\nBefore=a.service\n[Service]\nExecStart=/bin/c\n", "c.service")
    assert [[u.name for u in wave] for wave in start_order([a, b, c])] == [
        ["c.service"], ["a.service"], ["b.service"]]
    loop = service("[Unit]\nAfter=b.service\n[Service]\nExecStart=/bin/a\n", "a.service")
    with pytest.raises(UnitError, match="ordering cycle"):
        start_order([loop, b])
