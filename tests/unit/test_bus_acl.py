"""The router's access control as data: what each identity is granted, and the config file
``python -m ling.security.acl`` writes (tests/integration/test_bus_security.py enforces it)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
import zenoh

from ling.errors import InvalidArgument
from ling.security import acl, pki
from ling.settings import SettingsError

CREDENTIALS = pki.credentials(Path("/etc/ling/pki"), "router")


def rules_of(config: dict[str, Any], name: str) -> dict[tuple[str, str], list[str]]:
    """``name``'s allowed key expressions by (flow, message)."""
    policy = next(p for p in config["policies"] if p["id"] == name)
    rules = {r["id"]: r for r in config["rules"]}
    found = {}
    for rule in (rules[i] for i in policy["rules"]):
        assert rule["permission"] == "allow"
        found[(rule["flows"][0], rule["messages"][0])] = rule["key_exprs"]
    return found


def test_a_robot_is_granted_its_own_keys_only() -> None:
    config = acl.access_control(acl.Roster(["kuri-1", "kuri-2"]))
    assert config["default_permission"] == "deny" and config["enabled"] is True
    own = "ling/v1/robot/kuri-1"
    metrics = "ling/v1/metrics/robot-adapter/kuri-1"
    asked = [f"{own}/{t}" for t in ("env", "state", "camera", "place")]
    assert rules_of(config, "robot-adapter/kuri-1") == {
        ("ingress", "put"): [f"{own}/state", f"{own}/result", f"{own}/camera"],
        ("ingress", "declare_subscriber"): [f"{own}/action"],
        ("ingress", "declare_queryable"): [*asked, metrics],
        ("ingress", "reply"): [*asked, metrics],
        ("ingress", "liveliness_token"): ["ling/v1/alive/robot-adapter/kuri-1"],
        ("ingress", "declare_liveliness_subscriber"): ["ling/v1/alive/robot-adapter/kuri-1"],
        ("ingress", "liveliness_query"): ["ling/v1/alive/robot-adapter/kuri-1"],
        ("egress", "put"): [f"{own}/action"],
        ("egress", "query"): [*asked, metrics],
        ("egress", "liveliness_token"): ["ling/v1/alive/robot-adapter/kuri-1"],
        ("egress", "declare_subscriber"): [  # to its topics; every robot's, for its publishers
            *(f"ling/v1/robot/*/{topic}" for topic in ("state", "result", "camera")),
            *(f"{own}/{topic}" for topic in ("state", "result", "camera")),
        ],
    }
    subjects = {s["id"]: s["cert_common_names"] for s in config["subjects"]}
    assert subjects == {
        name: [name]
        for name in (
            "robot-adapter/kuri-1",
            "robot-adapter/kuri-2",
            "learner",
            "knowledge",
            "translator",
            "operator",
            "router",
        )
    }


def test_only_the_learner_puts_actions_and_only_knowledge_the_change_feed() -> None:
    config = acl.access_control(acl.Roster(["kuri-1"], ["operator", "operator/ann"]))
    puts = {
        policy["id"]: rules_of(config, policy["id"]).get(("ingress", "put"), [])
        for policy in config["policies"]
        if policy["id"] != "router"  # a peer router's: what the others put, passed on
    }
    assert puts == {
        "robot-adapter/kuri-1": [
            "ling/v1/robot/kuri-1/state",
            "ling/v1/robot/kuri-1/result",
            "ling/v1/robot/kuri-1/camera",
        ],
        "learner": ["ling/v1/robot/*/action"],
        "knowledge": ["ling/v1/knowledge/changes"],
        "translator": [],
        "operator": [],
        "operator/ann": [],
    }
    assert rules_of(config, "translator")[("egress", "put")] == ["ling/v1/knowledge/changes"]


def test_the_learner_follows_the_robots_tokens_and_holds_only_its_own() -> None:
    rules = rules_of(acl.access_control(acl.Roster(["kuri-1"])), "learner")
    own, robots = "ling/v1/alive/learner/**", "ling/v1/alive/robot-adapter/*"
    assert rules[("ingress", "liveliness_token")] == [own]
    assert rules[("ingress", "declare_liveliness_subscriber")] == [own, robots]
    assert rules[("egress", "liveliness_token")] == [own, robots]
    assert rules[("ingress", "liveliness_query")] == [own, robots]  # history: those there now


def test_routers_of_a_mesh_pass_each_other_everything() -> None:
    rules = rules_of(acl.access_control(acl.Roster(["kuri-1"])), "router")
    assert rules == {
        (flow, message): ["**"] for flow in ("ingress", "egress") for message in acl.MESSAGES
    }
    lone = acl.router_config(acl.Roster(["kuri-1"]), ["tls/127.0.0.1:0"], CREDENTIALS)
    assert "connect" not in lone
    peers = ["tls/zenohd-1.zenohd-mesh:7447", "tls/zenohd-2.zenohd-mesh:7447"]
    meshed = acl.router_config(acl.Roster(["kuri-1"]), ["tls/0.0.0.0:7447"], CREDENTIALS, peers)
    assert meshed["connect"] == {"endpoints": peers}
    with pytest.raises(SettingsError, match="tls/ endpoints only"):
        acl.router_config(acl.Roster(["kuri-1"]), ["tls/0.0.0.0:7447"], CREDENTIALS, ["tcp/a:1"])


def test_the_router_config_is_one_zenoh_takes() -> None:
    config = acl.router_config(acl.Roster(["kuri-1"]), ["tls/127.0.0.1:0"], CREDENTIALS)
    loaded = zenoh.Config.from_json5(json.dumps(config))
    assert json.loads(loaded.get_json("mode")) == "router"
    assert json.loads(loaded.get_json("transport/link/tls/enable_mtls")) is True
    assert json.loads(loaded.get_json("access_control/default_permission")) == "deny"
    with pytest.raises(SettingsError, match="tls/ endpoints only"):
        acl.router_config(acl.Roster(["kuri-1"]), ["tcp/0.0.0.0:7447"], CREDENTIALS)


def test_the_command_writes_the_router_config(capsys: pytest.CaptureFixture[str]) -> None:
    assert acl.main(["--robots", "kuri-1, kuri-2", "--pki-dir", "/etc/ling/pki"]) == 0
    config = json.loads(capsys.readouterr().out)
    assert config == acl.router_config(
        acl.Roster(["kuri-1", "kuri-2"]), acl.DEFAULT_LISTEN, CREDENTIALS
    )
    assert config["listen"] == {"endpoints": ["tls/[::]:7447"]} and "connect" not in config
    assert config["transport"]["link"]["tls"]["listen_certificate"] == "/etc/ling/pki/router.crt"
    own = ["--robots", "kuri-1", "--cert", "/run/tls/tls.crt", "--key", "/run/tls/tls.key"]
    assert acl.main([*own, "--ca", "/run/tls/ca.crt", "--listen", "tls/0.0.0.0:7447"]) == 0
    tls = json.loads(capsys.readouterr().out)["transport"]["link"]["tls"]
    assert acl.main([*own, "--mesh", "tls/zenohd-1.zenohd-mesh:7447, tls/other:7447"]) == 0
    connect = json.loads(capsys.readouterr().out)["connect"]
    assert connect == {"endpoints": ["tls/zenohd-1.zenohd-mesh:7447", "tls/other:7447"]}
    assert (tls["root_ca_certificate"], tls["connect_private_key"]) == (
        "/run/tls/ca.crt",
        "/run/tls/tls.key",
    )


@pytest.mark.parametrize(
    ("argv", "reason"),
    [
        (["--robots", "kuri-1", "--listen", "tcp/0.0.0.0:7447"], "tls/ endpoints only"),
        (["--robots", "kuri-1", "--mesh", "tcp/zenohd-1:7447"], "tls/ endpoints only"),
        (["--robots", "kuri-1", "--operators", "mallory"], "operator/<name>, not 'mallory'"),
        (["--robots", "kuri/1"], "must not contain"),
    ],
)
def test_the_command_refuses_what_would_open_the_bus(
    argv: list[str], reason: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert acl.main(argv) == 2
    err = capsys.readouterr().err
    assert reason in err and err.count("\n") == 1


def test_a_roster_checks_its_names() -> None:
    with pytest.raises(InvalidArgument):
        acl.Roster(["kuri-1"], ["operator/a*"])
