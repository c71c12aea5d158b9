"""The client's contract without a stack: bad input is exit 2, no stack is exit 5."""

import subprocess
import sys

from .conftest import free_port

STAIRS = [sys.executable, "-m", "runtime.cli"]


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*STAIRS, *args], capture_output=True, text=True, timeout=60)


def test_bad_goal_is_a_one_line_error():
    for args in (("goal", "nan", "0"), ("goal", "1", "0", "--radius", "-1"),
                 ("goal", "one", "0")):
        result = run(*args)
        assert result.returncode == 2, (args, result.stderr)
        assert len(result.stderr.strip().splitlines()) == 1, result.stderr


def test_no_stack_is_reported_not_hung():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    status = run("status", "--connect", endpoint)
    assert status.returncode == 5 and "no daemon answered" in status.stdout
    goal = run("goal", "1.0", "0.0", "--connect", endpoint, "--plan-timeout", "2")
    assert goal.returncode == 5 and "no answer from a planner" in goal.stderr
