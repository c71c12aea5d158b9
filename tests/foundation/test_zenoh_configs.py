"""Shipped Zenoh configs load, and the embedded default carries messages on loopback."""

import json
import threading
from pathlib import Path

import pytest
import zenoh

from runtime.service import BusConfig, open_session, zenoh_config

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("name", ["local", "pc", "robot"])
def test_shipped_configs_load(name):
    config = zenoh.Config.from_file(str(ROOT / "config" / "zenoh" / f"{name}.json5"))
    data = json.loads(config.get_json("scouting/multicast/enabled"))
    assert data is False, "no multicast: nothing leaves the configured endpoints"


def test_two_host_pair_points_at_each_other():
    pc = zenoh.Config.from_file(str(ROOT / "config/zenoh/pc.json5"))
    robot = zenoh.Config.from_file(str(ROOT / "config/zenoh/robot.json5"))
    assert json.loads(pc.get_json("connect/endpoints")) == json.loads(
        robot.get_json("listen/endpoints"))
    # only the PC dials: a robot-side peer that dialled across lost its own loopback peers
    # for 8-10 s after a cable pull in 3 of 5 runs (docs/reliability.md, "The link cut")
    assert json.loads(robot.get_json("connect/endpoints")) == []


def test_peers_on_loopback_exchange_messages(free_port):
    endpoint = f"tcp/127.0.0.1:{free_port}"
    a = open_session(BusConfig(listen=(endpoint,)))
    b = open_session(BusConfig(connect=(endpoint,)))
    got: list[bytes] = []
    event = threading.Event()

    def on_sample(sample):
        got.append(sample.payload.to_bytes())
        event.set()

    try:
        sub = b.declare_subscriber("stairs/test/v1/ping", on_sample)
        pub = a.declare_publisher("stairs/test/v1/ping")
        for _ in range(50):
            pub.put(b"ping")
            if event.wait(0.1):
                break
        assert got and got[0] == b"ping"
        sub.undeclare()
    finally:
        a.close()
        b.close()


def test_bus_config_from_file_adds_endpoints(free_port):
    bus = BusConfig(zenoh_config=str(ROOT / "config/zenoh/local.json5"),
                    listen=(f"tcp/127.0.0.1:{free_port}",))
    config = zenoh_config(bus)
    assert json.loads(config.get_json("listen/endpoints")) == [f"tcp/127.0.0.1:{free_port}"]
