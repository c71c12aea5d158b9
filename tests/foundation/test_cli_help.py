"""The `stairs` command line as an operator reads it: its own help per command, progress, counters."""

import io
import subprocess
import sys
from pathlib import Path

import pytest

from protocol import ExecutionState, ExecutionStatus, Heartbeat
from runtime.cli import build_parser, main, plain_text
from runtime.client import GoalProgress, format_heartbeat

ROOT = Path(__file__).resolve().parents[2]


def subcommands():
    parser, _modules = build_parser([])
    action = next(a for a in parser._actions if a.dest == "command")
    return parser, action.choices, {c.dest: c.help for c in action._choices_actions}


def test_every_command_has_its_own_help_without_markup():
    parser, commands, helps = subcommands()
    assert {"up", "ps", "down", "logs", "goal", "status", "cancel", "daemon", "plan"} <= set(
        commands)
    top = parser.format_help()
    assert "`" not in top.replace("`stairs COMMAND --help`", ""), top
    # goal, status and cancel share a module, not a help line
    assert len({helps["goal"], helps["status"], helps["cancel"]}) == 3
    for name, sub in commands.items():
        text = sub.format_help()
        assert "``" not in text and ":mod:" not in text, (name, text)
        assert helps[name] and helps[name][0].islower() and not helps[name].endswith("."), name
    assert "Exit codes: 0 goal reached" in commands["goal"].format_help()
    assert "heartbeats" in commands["status"].format_help()
    assert "finishes the step in progress" in commands["cancel"].format_help()
    assert "READY=1" in commands["up"].format_help()


def test_help_of_one_command_is_printed_and_exits_0(capsys):
    with pytest.raises(SystemExit) as done:
        main(["goal", "--help"])
    assert done.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: stairs goal") and "progress bar" in out


def test_plain_text_drops_restructuredtext_markup():
    assert plain_text("Run ``stairs daemon`` (:mod:`runtime.cli`, :class:`~a.B`) `x`") == \
        "Run stairs daemon (runtime.cli, a.B) x"


def test_a_command_loads_only_its_own_module():
    probe = ("import sys\nfrom runtime.cli import main\n"
             "code = main(['ps', '--state-dir', sys.argv[1]])\n"
             "print('LOADED', 'pybullet' in sys.modules, 'runtime.planning.cli' in sys.modules)\n")
    result = subprocess.run([sys.executable, "-c", probe, "/nonexistent/state"], cwd=ROOT,
                            capture_output=True, text=True, timeout=60)
    assert "LOADED False False" in result.stdout, result.stdout + result.stderr


def statuses():
    return [ExecutionStatus(plan_id="p", state=ExecutionState.EXECUTING, step_index=-1,
                            steps_total=4),
            ExecutionStatus(plan_id="p", state=ExecutionState.EXECUTING, step_index=0,
                            steps_total=4),
            ExecutionStatus(plan_id="p", state=ExecutionState.EXECUTING, step_index=0,
                            steps_total=4),
            ExecutionStatus(plan_id="p", state=ExecutionState.EXECUTING, step_index=2,
                            steps_total=4),
            ExecutionStatus(plan_id="p", state=ExecutionState.DONE, step_index=3,
                            steps_total=4)]


def test_goal_progress_is_one_line_per_change_without_a_terminal():
    out = io.StringIO()
    progress = GoalProgress(out, tty=False)
    for status in statuses():
        progress.update(status)
    progress.close()
    assert out.getvalue().splitlines() == [
        "  executing: step 0/4", "  executing: step 1/4", "  executing: step 3/4",
        "  done: step 4/4"]


def test_goal_progress_is_a_bar_redrawn_in_place_on_a_terminal():
    out = io.StringIO()
    now = [100.0]
    progress = GoalProgress(out, tty=True, width=85, clock=lambda: now[0])
    for status in statuses():
        now[0] += 0.5
        progress.update(status)
    progress.close()
    text = out.getvalue()
    assert text.endswith("\n") and text.count("\n") == 1, "one line, redrawn"
    frames = text.rstrip("\n").split("\r")[1:]
    assert len(frames) == 5 and all(len(f) <= 84 for f in frames)
    assert frames[0].startswith("[" + "-" * 10) and "step 0/4 executing 0.5 s" in frames[0]
    assert "step 3/4 executing 2.0 s" in frames[3]
    filled = frames[3][1:frames[3].index("]")]
    assert filled == "#" * 15 + "-" * 15, "2 of 4 steps done: half the bar"
    assert frames[4].startswith("[" + "#" * len(filled) + "]") and "step 4/4 done" in frames[4]


def test_status_prints_every_counter_with_the_key_ones_first():
    hb = Heartbeat(sender="planner", state="ready", uptime_s=12.5,
                   counters={"sent.Heartbeat": 12, "received.DepthFrame": 300, "plans": 2,
                             "frames_fused": 290, "rejected_messages": 1, "overruns": 0})
    lines = format_heartbeat(hb, width=50)
    assert lines[0] == "planner  ready      up     12.5 s"
    body = " ".join(lines[1:]).split()
    assert body[:4] == ["frames_fused=290", "plans=2", "overruns=0", "rejected_messages=1"]
    assert set(body[4:]) == {"received.DepthFrame=300", "sent.Heartbeat=12"}
    assert all(len(line) <= 50 for line in lines)


def test_a_walk_that_ends_early_says_at_which_step():
    out = io.StringIO()
    progress = GoalProgress(out, tty=False)
    for index in (-1, 0, 1, 2):
        progress.update(ExecutionStatus(plan_id="p", state=ExecutionState.EXECUTING,
                                        step_index=index, steps_total=8))
    fallen = ExecutionStatus(plan_id="p", state=ExecutionState.FALLEN, step_index=-1,
                             steps_total=8, detail="the robot reports a fall")
    progress.update(fallen)
    assert out.getvalue().splitlines()[-1] == "  fallen: step 3/8 (the robot reports a fall)"
    assert progress.completed_steps(fallen) == 2
