"""``python -m runtime.viz``: the live viewer an operator opens, and its bad-input errors."""

import os
import signal
import subprocess
import sys
import time
import urllib.request
import warnings
from pathlib import Path

import rerun.chunk as rr_chunk

from runtime.launch import free_tcp_port
from runtime.viz.viewer import rerun_executable

from .conftest import wait_until

ROOT = Path(__file__).resolve().parents[2]
VIZ = [sys.executable, "-m", "runtime.viz"]


def _listening_addresses(port: int) -> set[str]:
    """Local addresses (hex, as in /proc/net/tcp) listening on ``port``."""
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        if not os.path.exists(table):
            continue
        for line in Path(table).read_text().splitlines()[1:]:
            fields = line.split()
            address, hex_port = fields[1].rsplit(":", 1)
            if int(hex_port, 16) == port and fields[3] == "0A":  # LISTEN
                found.add(address)
    return found


def test_serve_hosts_the_web_viewer_on_loopback_only_and_stops_with_the_bridge(tmp_path):
    grpc_port, web_port = free_tcp_port(), free_tcp_port()
    log = tmp_path / "viz.log"
    with open(log, "wb") as out:
        bridge = subprocess.Popen(
            [*VIZ, "--serve", "--config", "config/viz.toml", "--set", f"viewer_port={grpc_port}",
             "--set", f"web_port={web_port}", "--set", 'bus.zenoh_config=""'],
            cwd=ROOT, stdout=out, stderr=subprocess.STDOUT)
    try:
        wait_until(lambda: "web viewer: open" in log.read_text() or bridge.poll() is not None,
                   30, "the web viewer's address in the log")
        assert bridge.poll() is None, log.read_text()[-2000:]
        page = next(line for line in log.read_text().splitlines() if "web viewer: open" in line)
        assert f"http://127.0.0.1:{web_port}/?url=rerun%2Bhttp" in page
        with urllib.request.urlopen(f"http://127.0.0.1:{web_port}/", timeout=10) as response:
            assert response.status == 200
            assert b"<html" in response.read(4096).lower()
        for port in (grpc_port, web_port):
            assert _listening_addresses(port) == {"0100007F"}, port  # 127.0.0.1, nothing else
    finally:
        bridge.send_signal(signal.SIGTERM)
        code = bridge.wait(timeout=15)
    assert code == 0, log.read_text()[-2000:]
    deadline = time.monotonic() + 5
    while _listening_addresses(web_port) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _listening_addresses(web_port), "the served viewer outlived the bridge"


def test_bad_viewer_settings_are_one_line_errors_with_exit_2():
    for args, words in ((["--set", "viewer=browser"], "viewer: must be one of"),
                        (["--set", "web_port=0"], "web_port"),
                        (["--config", "no/such/viz.toml"], "no such file")):
        result = subprocess.run([*VIZ, *args], cwd=ROOT, capture_output=True, text=True,
                                timeout=60)
        assert result.returncode == 2, (args, result.stderr)
        assert words in result.stderr and len(result.stderr.strip().splitlines()) == 1, (
            args, result.stderr)


def test_spawn_without_a_display_says_so_and_exits_2():
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    result = subprocess.run([*VIZ, "--spawn", "--config", "config/viz.toml", "--set",
                             'bus.zenoh_config=""'], cwd=ROOT, capture_output=True, text=True,
                            timeout=60, env=env)
    assert result.returncode == 2, result.stderr
    assert "no display" in result.stderr and "viewer=serve" in result.stderr


def test_connect_streams_the_robot_model_and_layout_to_a_running_viewer(tmp_path):
    port = free_tcp_port()
    received = tmp_path / "received.rrd"
    # a running viewer's stand-in: the rerun server saving what it receives
    viewer = subprocess.Popen([rerun_executable(), "--bind", "127.0.0.1", "--port", str(port),
                               "--save", str(received)], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, start_new_session=True)
    log = tmp_path / "viz.log"
    try:
        wait_until(lambda: _listening_addresses(port), 20, "the viewer listening")
        with open(log, "wb") as out:
            bridge = subprocess.Popen(
                [*VIZ, "--connect", f"rerun+http://127.0.0.1:{port}/proxy", "--config",
                 "config/viz.toml", "--set", 'bus.zenoh_config=""'],
                cwd=ROOT, stdout=out, stderr=subprocess.STDOUT)
        try:
            wait_until(lambda: "ready" in log.read_text() or bridge.poll() is not None, 30,
                       "the bridge ready")
            wait_until(lambda: received.exists() and received.stat().st_size > 50_000, 20,
                       "the model streamed")
        finally:
            bridge.send_signal(signal.SIGTERM)
            assert bridge.wait(timeout=15) == 0, log.read_text()[-2000:]
    finally:
        os.killpg(viewer.pid, signal.SIGTERM)
        viewer.wait(timeout=10)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a streamed file has no footer: read it whole
        reader = rr_chunk.RrdReader(received)
        entities = {chunk.to_record_batch().schema.metadata[b"rerun:entity_path"].decode()
                    for chunk in reader.stream()}
        assert reader.blueprints(), "no layout sent to the viewer"
    assert {"/world/NaoH25V50", "/tf_static", "/plots/com/x"} <= entities
