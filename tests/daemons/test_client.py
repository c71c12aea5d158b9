"""The client's contract without a stack: bad input is exit 2, no stack is exit 5."""

import subprocess
import sys
from pathlib import Path

from .conftest import free_port

STAIRS = [sys.executable, "-m", "runtime.cli"]
ROOT = Path(__file__).resolve().parents[2]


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


def test_a_client_config_file_gives_the_tools_a_zenoh_config_and_identity(tmp_path):
    import argparse

    from runtime.client import DEFAULT_ENDPOINTS, add_arguments, client_bus

    parser = argparse.ArgumentParser()
    add_arguments(parser, "status")
    (tmp_path / "client.toml").write_text(
        '[bus]\nzenoh_config = "secure-local.json5"\ncredentials = "/etc/x/operator.credentials"\n'
        'connect = ["tcp/127.0.0.1:7000"]\nrobot = "nao2"\n')
    bus, base_dir = client_bus(parser.parse_args(["--config", str(tmp_path / "client.toml")]))
    assert (bus.zenoh_config, bus.credentials, bus.connect, bus.robot) == (
        "secure-local.json5", "/etc/x/operator.credentials", ("tcp/127.0.0.1:7000",), "nao2")
    assert base_dir == str(tmp_path)  # relative paths are the file's, as in a daemon's config
    # the command line wins; its paths are the shell's
    bus, _ = client_bus(parser.parse_args([
        "--config", str(tmp_path / "client.toml"), "--credentials", "guest.credentials",
        "--connect", "tcp/127.0.0.1:7001"]))
    assert bus.credentials == str(Path("guest.credentials").resolve())
    assert bus.connect == ("tcp/127.0.0.1:7001",)
    bus, base_dir = client_bus(parser.parse_args([]))
    assert bus.connect == DEFAULT_ENDPOINTS and bus.zenoh_config == "" and base_dir == ""


def test_a_bad_client_config_or_identity_is_a_one_line_error(tmp_path):
    (tmp_path / "bad.toml").write_text("[bus]\nno_such = 1\n")
    (tmp_path / "secure.toml").write_text(
        f'[bus]\nzenoh_config = "{ROOT / "config/zenoh/secure-local.json5"}"\n')
    missing = tmp_path / "nobody.credentials"
    for args in (("status", "--config", str(tmp_path / "nosuch.toml")),
                 ("status", "--config", str(tmp_path / "bad.toml")),
                 ("cancel", "--config", str(tmp_path / "secure.toml")),  # mutual TLS, no identity
                 ("goal", "1", "0", "--credentials", str(missing))):
        result = run(*args)
        assert result.returncode == 2, (args, result.stdout, result.stderr)
        assert len(result.stderr.strip().splitlines()) == 1, result.stderr
