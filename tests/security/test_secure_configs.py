"""The secured Zenoh configs, credentials files, and mutual TLS between the two hosts (loopback).

Fast, in-process sessions opened through ``runtime.service.open_session`` from
the shipped ``config/zenoh/secure-*.json5`` with credentials made here
(``runtime.credentials``, with the ``openssl`` command line tool: a CA, a
certificate and a password per identity).
"""

from __future__ import annotations

import json
import shutil
import threading
import time
from pathlib import Path

import pytest
import zenoh

from bench.support.access_trials import free_port, intruder_plan, write_credentials
from protocol import FootstepPlan, Keys, encode
from protocol.errors import ConfigError
from runtime.access import CredentialsError, opens_of, read_credentials, read_users
from runtime.bus import Bus
from runtime.service import BusConfig, open_session, zenoh_config

ROOT = Path(__file__).resolve().parents[2]
ZENOH = ROOT / "config" / "zenoh"
SECURE = ["secure-local", "secure-pc", "secure-robot"]
KEYS = Keys("nao")
ARRIVAL_S = 3.0  # [s] a link opens and a message crosses it well within this


def load(name: str) -> zenoh.Config:
    return zenoh.Config.from_file(str(ZENOH / f"{name}.json5"))


def test_secured_configs_share_one_set_of_access_rules():
    rules = [json.loads(load(name).get_json("access_control")) for name in SECURE]
    assert rules[0]["enabled"] and rules[0]["default_permission"] == "deny"
    assert rules[1] == rules[0] and rules[2] == rules[0]
    # every identity is named by its certificate, known on both ends of a link
    subjects = {s["id"]: s for s in rules[0]["subjects"]}
    assert all(s.get("usernames") is None for s in subjects.values())
    names = {i: s["cert_common_names"] for i, s in subjects.items() if i != "anyone"}
    assert names == {"robot": ["sim"], "gait": ["gait"], "planner": ["planner"],
                     "viz": ["viz"], "clients": ["operator"]}
    by_rule = {r["id"]: r for r in rules[0]["rules"]}
    granted: dict[str, list[str]] = {}
    for policy in rules[0]["policies"]:
        for rule in policy["rules"]:
            granted.setdefault(rule, []).extend(policy["subjects"])

    def who_may(message: str, key: str) -> set[str]:
        return {subject for rule_id, rule in by_rule.items()
                if rule["flows"] == ["ingress"] and message in rule["messages"]
                and key in rule["key_exprs"] for subject in granted.get(rule_id, [])}

    # each key from the one identity that publishes it, the state keys included
    owners = {"plan": "planner", "map": "planner", "planner_tree": "planner",
              "joint_command": "gait", "gait_state": "gait", "base_pose": "gait",
              "plan_ack": "gait", "execution_status": "gait", "robot_state": "robot",
              "depth": "robot"}
    for topic, owner in owners.items():
        assert who_may("put", f"stairs/*/v1/{topic}") == {owner}, topic
    # a walk is cancelled by a client, or by the planner when a step left is blocked
    assert who_may("put", "stairs/*/v1/cancel") == {"clients", "planner"}
    assert who_may("query", "stairs/*/v1/goal") == {"clients"}
    assert who_may("reply", "stairs/*/v1/goal") == {"planner"}
    assert who_may("declare_queryable", "stairs/*/v1/goal") == {"planner"}
    for name, subject in (("sim", "robot"), ("gait", "gait"), ("planner", "planner"),
                          ("viz", "viz")):
        assert who_may("put", f"stairs/*/v1/heartbeat/{name}") == {subject}
        assert who_may("liveliness_token", f"stairs/*/v1/alive/{name}") == {subject}
    # anyone let in may subscribe, and only that
    anyone = {r for r in granted if "anyone" in granted[r]}
    assert {m for r in anyone if by_rule[r]["flows"] == ["ingress"]
            for m in by_rule[r]["messages"]} == {
        "declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"}


@pytest.mark.parametrize("name", SECURE)
def test_secured_configs_are_mutual_tls_only(name):
    config = load(name)
    assert json.loads(config.get_json("transport/link/tls/enable_mtls")) is True
    opens = json.loads(config.get_json("metadata"))["stairs"]["opens"]
    assert all(e.startswith("tls/") for endpoints in opens.values() for e in endpoints)


@pytest.mark.parametrize("name", SECURE)
def test_secured_configs_name_no_gossip_and_who_opens_what(name):
    config = load(name)
    assert json.loads(config.get_json("scouting/multicast/enabled")) is False
    assert json.loads(config.get_json("scouting/gossip/enabled")) is False
    # a listener learns the opener's name: the gait never opens to the planner, the
    # simulator never to the gait, and the planner opens to both
    opens = json.loads(config.get_json("metadata"))["stairs"]["opens"]
    if "planner" in opens:
        assert any(e.endswith(":7448") for e in opens["planner"])
    if "gait" in opens:
        assert any(e.endswith(":7449") for e in opens["gait"])
        assert not any(e.endswith(":7447") for e in opens["gait"])
    if "sim" in opens:
        assert not any(e.endswith((":7447", ":7448")) for e in opens["sim"])


def test_two_host_secured_configs_point_at_each_other():
    pc = json.loads(load("secure-pc").get_json("metadata"))["stairs"]["opens"]
    robot = json.loads(load("secure-robot").get_json("metadata"))["stairs"]["opens"]
    assert "tls/192.0.2.20:7448" in pc["planner"]  # planner -> gait across the cable
    assert {"tls/192.0.2.20:7448", "tls/192.0.2.20:7449"} <= set(pc["viz"])  # viz -> robot
    # the robot's side dials nothing across the cable (docs/reliability.md, "The link cut")
    assert not [e for endpoints in robot.values() for e in endpoints if "192.0.2.10" in e]


def test_credentials_files_are_checked_with_a_one_line_error(tmp_path):
    good = tmp_path / "gait.credentials"
    good.write_text("# the gait\ngait:s3cret\n")
    assert read_credentials(str(good)).user == "gait"
    assert "s3cret" not in repr(read_credentials(str(good)))
    cases = {"two.credentials": ("a:1\nb:2\n", "expected one user:password line"),
             "nocolon.credentials": ("gait\n", "line 1: expected user:password"),
             "empty-password.credentials": ("gait:\n", "expected user:password")}
    for file_name, (text, message) in cases.items():
        (tmp_path / file_name).write_text(text)
        with pytest.raises(CredentialsError, match=message) as info:
            read_credentials(str(tmp_path / file_name))
        assert str(tmp_path / file_name) in str(info.value) and "\n" not in str(info.value)
    (tmp_path / "users").write_text("a:1\nb:2\na:3\n")
    with pytest.raises(CredentialsError, match="line 3: user 'a' listed twice"):
        read_users(str(tmp_path / "users"))
    with pytest.raises(CredentialsError, match="no such file"):
        read_credentials(str(tmp_path / "missing"))


def test_a_daemon_config_names_its_credentials_and_gets_its_links(tmp_path):
    files = write_credentials(tmp_path)
    bus = BusConfig(zenoh_config="zenoh/secure-local.json5", credentials=str(files["gait"]),
                    users=str(files["users"]))
    config = zenoh_config(bus, base_dir=str(ROOT / "config"))
    auth = json.loads(config.get_json("transport/auth/usrpwd"))
    assert auth["user"] == "gait" and auth["dictionary_file"] == str(files["users"])
    assert json.loads(config.get_json("connect/endpoints")) == opens_of(config, "gait")
    tls = json.loads(config.get_json("transport/link/tls"))  # its certificate, beside
    assert tls["connect_certificate"] == tls["listen_certificate"] == str(
        files["gait"].with_suffix(".pem"))
    assert tls["root_ca_certificate"] == str(files["ca"]) and tls["enable_mtls"] is True
    # a daemon's own [bus] connect wins over the config's links; with a certificate, TLS
    bus.connect = ("tcp/127.0.0.1:1",)
    config = zenoh_config(bus, base_dir=str(ROOT / "config"))
    assert json.loads(config.get_json("connect/endpoints")) == ["tls/127.0.0.1:1"]
    with pytest.raises(ConfigError, match="no such file"):
        zenoh_config(BusConfig(credentials=str(tmp_path / "nope")))


def test_a_tool_without_a_bus_table_takes_its_credentials_from_the_environment(
        tmp_path, monkeypatch):
    files = write_credentials(tmp_path)
    monkeypatch.setenv("STAIRS_ZENOH_CREDENTIALS", str(files["operator"]))
    auth = json.loads(zenoh_config(BusConfig()).get_json("transport/auth/usrpwd"))
    assert auth["user"] == "operator"


# --- sessions -------------------------------------------------------------------------


class Received:
    def __init__(self) -> None:
        self.plans: list[str] = []
        self.event = threading.Event()

    def __call__(self, _envelope, plan: FootstepPlan) -> None:
        self.plans.append(plan.plan_id)
        self.event.set()


def send_until(bus: Bus, received: Received, seconds: float) -> None:
    publisher = bus.publisher(KEYS.plan, FootstepPlan)
    deadline = time.monotonic() + seconds
    i = 0
    while time.monotonic() < deadline and not received.event.is_set():
        publisher.put(intruder_plan(i))
        i += 1
        received.event.wait(0.05)


def gait_and_planner(tmp_path, gait_config, planner_config, endpoint, *, planner_user="planner",
                     tls_overrides=None):
    """A gait session listening on ``endpoint`` and a planner session dialling it.

    ``tls_overrides`` (Zenoh config keys) change the planner's side only.
    """
    files = write_credentials(tmp_path / "credentials")
    if planner_user != "planner":
        files["planner"] = files[planner_user]

    def bus(name, zenoh_file, **kw):
        return BusConfig(zenoh_config=str(ZENOH / f"{zenoh_file}.json5"),
                         credentials=str(files[name]), users=str(files["users"]),
                         shared_memory=False, **kw)

    sessions = []

    def opened(b, overrides):
        config = zenoh_config(b)
        for key, value in overrides.items():
            config.insert_json5(key, json.dumps(value))
        session = zenoh.open(config)
        sessions.append(session)
        return session

    gait = opened(bus("gait", gait_config, listen=(endpoint,)), {})
    planner = opened(bus("planner", planner_config, connect=(endpoint,)), tls_overrides or {})
    return gait, planner, sessions


def test_only_the_planner_identity_gets_a_plan_to_the_gait(tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    for user, expected in (("planner", True), ("operator", False)):
        gait, planner, sessions = gait_and_planner(tmp_path / user, "secure-local",
                                                   "secure-local", endpoint, planner_user=user)
        try:
            received = Received()
            Bus(gait, KEYS, "gait").subscribe(KEYS.plan, FootstepPlan, received)
            time.sleep(0.5)
            send_until(Bus(planner, KEYS, user), received, ARRIVAL_S)
            assert bool(received.plans) is expected, user
        finally:
            for session in sessions:
                session.close()


@pytest.fixture(scope="module")
def foreign(tmp_path_factory):
    """Credentials of another installation (another CA)."""
    if shutil.which("openssl") is None:
        pytest.skip("the openssl command line tool is not installed (apt-get install openssl)")
    return write_credentials(tmp_path_factory.mktemp("foreign"))


def test_the_two_host_configs_carry_the_planners_plans_over_mutual_tls(tmp_path):
    endpoint = f"tls/127.0.0.1:{free_port()}"
    gait, planner, sessions = gait_and_planner(tmp_path, "secure-robot", "secure-pc", endpoint)
    try:
        received = Received()
        Bus(gait, KEYS, "gait").subscribe(KEYS.plan, FootstepPlan, received)
        time.sleep(0.5)
        send_until(Bus(planner, KEYS, "planner"), received, ARRIVAL_S)
        assert received.plans, "no plan crossed the TLS link"
    finally:
        for session in sessions:
            session.close()


def test_a_planner_of_another_ca_is_refused(tmp_path, foreign):
    endpoint = f"tls/127.0.0.1:{free_port()}"
    gait, planner, sessions = gait_and_planner(
        tmp_path, "secure-robot", "secure-pc", endpoint,
        tls_overrides={"transport/link/tls/connect_certificate":
                       str(foreign["planner"].with_suffix(".pem")),
                       "transport/link/tls/connect_private_key":
                       str(foreign["planner"].with_suffix(".key"))})
    try:
        received = Received()
        Bus(gait, KEYS, "gait").subscribe(KEYS.plan, FootstepPlan, received)
        time.sleep(0.5)
        send_until(Bus(planner, KEYS, "planner"), received, 1.5)
        assert not received.plans
        assert not list(planner.info.peers_zid())
    finally:
        for session in sessions:
            session.close()


def test_a_planner_trusting_another_ca_does_not_talk_to_the_robot(tmp_path, foreign):
    endpoint = f"tls/127.0.0.1:{free_port()}"
    gait, planner, sessions = gait_and_planner(
        tmp_path, "secure-robot", "secure-pc", endpoint,
        tls_overrides={"transport/link/tls/root_ca_certificate": str(foreign["ca"])})
    try:
        received = Received()
        Bus(gait, KEYS, "gait").subscribe(KEYS.plan, FootstepPlan, received)
        time.sleep(0.5)
        send_until(Bus(planner, KEYS, "planner"), received, 1.5)
        assert not received.plans
        assert not list(planner.info.peers_zid())
    finally:
        for session in sessions:
            session.close()


def test_a_plain_tcp_peer_cannot_talk_to_a_tls_listener(tmp_path):
    port = free_port()
    files = write_credentials(tmp_path)
    gait = open_session(BusConfig(zenoh_config=str(ZENOH / "secure-robot.json5"),
                                  credentials=str(files["gait"]), users=str(files["users"]),
                                  listen=(f"tcp/127.0.0.1:{port}",)))  # taken as tls/
    try:
        received = Received()
        Bus(gait, KEYS, "gait").subscribe(KEYS.plan, FootstepPlan, received)
        planner = open_session(BusConfig(connect=(f"tcp/127.0.0.1:{port}",)))  # no identity
        try:
            time.sleep(0.5)
            publisher = planner.declare_publisher(KEYS.plan)
            for i in range(20):
                publisher.put(encode(intruder_plan(i), sender="planner"))
                time.sleep(0.02)
            time.sleep(0.3)
            assert not received.plans
        finally:
            planner.close()
    finally:
        gait.close()
