"""The secured stack refuses intruders: no credentials, a wrong password, no permission, a forged certificate.

One run of ``bench/support/access_trials.py`` (the real planner, gait and simulator
daemons on the shipped ``config/zenoh/secure-local.json5``, loopback ports of
their own): each intruder sends 100 goals, 100 plans, 100 cancels, 100 joint
commands and 100 undecodable messages on each state key (robot state, gait
state, base pose, status). The same traffic from the identities allowed to send
it is counted the same way, so a count of 0 means refused, not unseen.
"""

from __future__ import annotations

import pytest

from bench.support.access_trials import INTRUDERS, STATE_DELIVERIES, run_access_trials

N = 100


@pytest.fixture(scope="module")
def trials(tmp_path_factory):
    try:
        return run_access_trials(n=N, work_dir=tmp_path_factory.mktemp("access"))
    except Exception as exc:  # the logs of the daemons are in the message
        pytest.fail(f"access trials did not run: {exc}")


def test_no_unauthorized_goal_or_command_is_accepted(trials):
    assert trials["unauthorized_goals_sent"] == len(INTRUDERS) * N
    assert trials["unauthorized_goals_accepted"] == 0
    assert trials["unauthorized_commands_sent"] == len(INTRUDERS) * 3 * N
    assert trials["unauthorized_commands_accepted"] == 0
    assert trials["unauthorized_states_sent"] == len(INTRUDERS) * N * STATE_DELIVERIES
    assert trials["unauthorized_states_accepted"] == 0
    for kind, counts in trials["per_intruder"].items():
        assert counts["goals_answered"] == 0, kind
        assert counts["plans_received"] == counts["plans_acked"] == 0, kind
        assert counts["cancels_received"] == 0, kind
        assert counts["joint_commands_received"] == 0, kind
        assert counts["states_received"] == 0, kind


def test_the_counts_see_traffic_from_the_allowed_identities(trials):
    # cancels: N from the operator, N from the planner (its stop before a blocked step)
    assert trials["control"] == {"goals_answered": N, "plans_received": N,
                                 "cancels_received": 2 * N, "joint_commands_received": N,
                                 "states_received": N * STATE_DELIVERIES}


def test_a_refused_peer_hears_nothing_a_valid_one_without_permission_does(trials):
    # peer mode: a refused session opens without an error and simply sees no one
    for refused in ("no-credentials", "wrong-password", "foreign-certificate"):
        assert trials["per_intruder"][refused]["intruder_heartbeats_seen"] == 0, refused
    # the viz identity is let in (it may listen) but may publish only its heartbeat
    assert trials["per_intruder"]["no-permission"]["intruder_heartbeats_seen"] > 0


def test_daemons_stay_healthy_and_serve_an_authorized_client(trials):
    assert trials["daemons_alive"]
    assert trials["authorized_goal_accepted"], trials["authorized_goal_reason"]


def test_the_client_tools_on_their_own_config_speak_for_a_listed_client_only(trials):
    # `stairs goal/cancel/status --config FILE`: the secured Zenoh config and an identity.
    # operator is listed as a client: its goal is planned (exit 0, --no-follow), its cancel
    # reaches the gait. guest has a valid certificate and password but is no client: its
    # goal is never answered (exit 5), its cancel never arrives; reading the heartbeats
    # (stairs status) is open to any identity of the installation.
    tools = trials["client_tools"]
    operator, guest = tools["operator"], tools["guest"]
    assert operator["goal_exit"] == 0, operator["goal_output"]
    assert "plan " in operator["goal_output"] and " steps" in operator["goal_output"]
    assert operator["cancel_exit"] == 0 and operator["cancels_received"] == 1
    assert guest["goal_exit"] == 5, guest["goal_output"]
    assert guest["cancel_exit"] == 0 and guest["cancels_received"] == 0
    for who in (operator, guest):
        assert who["status_exit"] == 0 and who["status_daemons"] == ["gait", "planner", "sim"]
