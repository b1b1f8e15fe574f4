"""Settings: every service reads its variables one way, says what is wrong, and documents them."""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from pathlib import Path

import pytest
import zenoh

from knowledge.config import KnowledgeSettings
from learner.config import LearnerSettings
from ling.bus import zenoh_config
from ling.limits import REDIS_TIMEOUT_S
from ling.security import pki
from ling.settings import (
    BusConfig,
    RedisTarget,
    Settings,
    SettingsError,
    help_text,
    load,
    redacted,
    variables,
)
from ling.settings.docs import main as docs_main
from ling.settings.docs import models_in, render
from robot_adapter.config import RobotAdapterSettings
from translator.config import TranslatorSettings

ROOT = Path(__file__).resolve().parents[2]
SERVICES: list[type[Settings]] = [
    TranslatorSettings,
    LearnerSettings,
    KnowledgeSettings,
    RobotAdapterSettings,
]
Env = Callable[..., None]
TLS_KEYS = (
    "root_ca_certificate",
    "listen_certificate",
    "listen_private_key",
    "connect_certificate",
    "connect_private_key",
    "enable_mtls",
    "verify_name_on_connect",
)


def get(conf: zenoh.Config, key: str) -> object:
    return json.loads(conf.get_json(key))


def test_defaults_are_those_of_before(ling_env: Env) -> None:
    learner = load(LearnerSettings)
    assert learner.grpc_address == "127.0.0.1:50053" and learner.redis_url is None
    assert learner.teaching.top_p == 5 and learner.teaching.robot_timeout == 30.0
    assert load(KnowledgeSettings).knowledge_db == Path("var/knowledge/knowledge.db")
    assert load(TranslatorSettings).translator_top_k == 5
    bus = load(KnowledgeSettings).zenoh
    assert (bus.mode, bus.listen, bus.connect, bus.config, bus.config_override) == (
        "peer",
        (),
        (),
        None,
        (),
    )


def test_values_are_read_typed_and_empty_ones_count_as_unset(ling_env: Env) -> None:
    ling_env(
        LING_LEARNER_TOP_P="7",
        LING_LEARNER_STEP_SECONDS="0.5",
        LING_REDIS_URL="",
        LING_LOG_LEVEL="debug",
        LING_ZENOH_CONNECT="tcp/127.0.0.1:7447, tcp/[::1]:7448",
    )
    learner = load(LearnerSettings)
    assert (learner.learner_top_p, learner.teaching.step_seconds) == (7, 0.5)
    assert learner.redis_url is None and learner.log_level == "DEBUG"
    assert learner.zenoh.connect == ("tcp/127.0.0.1:7447", "tcp/[::1]:7448")


def test_a_redis_password_is_never_shown(ling_env: Env) -> None:
    assert redacted("from redis://knowledge:s3cret@redis:6379/0 and rediss://:p@ss@h/1") == (
        "from redis://knowledge:***@redis:6379/0 and rediss://:***@h/1"
    )
    for same in ("redis://redis:6379/0", "redis://user@h/0", "unix:///run/redis.sock", "x: y@z"):
        assert redacted(same) == same
    ling_env(LING_REDIS_URL="rediss://knowledge:s3cret@redis:6380/0")
    settings = load(KnowledgeSettings)
    assert settings.redis == RedisTarget("rediss://knowledge:s3cret@redis:6380/0")
    assert settings.redis.where == "rediss://knowledge:***@redis:6380/0"
    assert "s3cret" not in repr(settings) and "s3cret" not in str(settings)
    ling_env(LING_REDIS_URL="http://knowledge:s3cret@redis:6380/0")
    with pytest.raises(SettingsError) as raised:
        load(KnowledgeSettings)
    assert "knowledge:***@redis" in str(raised.value) and "s3cret" not in str(raised.value)


def test_redis_tls_files_go_with_a_rediss_url(ling_env: Env, tmp_path: Path) -> None:
    ca, cert, key = (tmp_path / name for name in ("ca.crt", "me.crt", "me.key"))
    for path in (ca, cert, key):
        path.write_text("PEM")
    ling_env(LING_REDIS_URL="rediss://redis:6380/0", LING_REDIS_CA=str(ca))
    assert load(LearnerSettings).redis == RedisTarget("rediss://redis:6380/0", ca)
    timeouts = {"socket_timeout": REDIS_TIMEOUT_S, "socket_connect_timeout": REDIS_TIMEOUT_S}
    assert RedisTarget("rediss://r", ca, cert, key).options() == {
        **timeouts,
        "ssl_ca_certs": str(ca),
        "ssl_certfile": str(cert),
        "ssl_keyfile": str(key),
    }
    assert RedisTarget("redis://r").options() == timeouts
    for wrong, said in (
        ({"LING_REDIS_URL": "redis://redis:6379/0", "LING_REDIS_CA": str(ca)}, "rediss://"),
        ({"LING_REDIS_CA": str(tmp_path / "none.crt")}, "not a readable file"),
        ({"LING_REDIS_KEY": str(key), "LING_REDIS_CA": str(ca)}, "needs LING_REDIS_CERT"),
    ):
        ling_env(**{"LING_REDIS_URL": "rediss://redis:6380/0", **wrong})
        with pytest.raises(SettingsError, match=said):
            load(LearnerSettings)
        for name in wrong:
            ling_env(**{name: ""})  # empty is unset


def test_a_redis_cluster_is_said_by_its_own_variable(ling_env: Env) -> None:
    ling_env(LING_REDIS_URL="redis://redis-0:6379/0")
    assert load(KnowledgeSettings).redis == RedisTarget("redis://redis-0:6379/0", cluster=False)
    ling_env(LING_REDIS_CLUSTER="true")
    assert load(LearnerSettings).redis == RedisTarget("redis://redis-0:6379/0", cluster=True)
    ling_env(LING_REDIS_CLUSTER="sometimes")
    with pytest.raises(SettingsError, match="LING_REDIS_CLUSTER"):
        load(LearnerSettings)


@pytest.mark.parametrize(
    ("model", "variable", "value", "said"),
    [
        (LearnerSettings, "LING_LEARNER_TOP_P", "25", "allowed: an integer, 0 to 20"),
        (LearnerSettings, "LING_LEARNER_STEP_SECONDS", "soon", "valid number"),
        (LearnerSettings, "LING_FLEET", "a/b", "must not contain any of"),
        (LearnerSettings, "LING_REDIS_URL", "http://x", "must start with redis://"),
        (KnowledgeSettings, "LING_KNOWLEDGE_REDIS_PREFIX", "a{b}", "letters, digits"),
        (TranslatorSettings, "LING_TRANSLATOR_TOP_K", "0", "1 to 20"),
        (TranslatorSettings, "LING_GRPC_ADDRESS", "nowhere", "host:port"),
        (TranslatorSettings, "LING_LOG_FORMAT", "xml", "text | json"),
        (KnowledgeSettings, "LING_ZENOH_MODE", "mesh", "peer | client | router"),
        (KnowledgeSettings, "LING_ZENOH_CONFIG", "/no/such.json5", "not a Zenoh config file"),
        (KnowledgeSettings, "LING_ZENOH_CONFIG_OVERRIDE", "mode", "not key/path=json5value"),
        (KnowledgeSettings, "LING_ZENOH_CONFIG_OVERRIDE", "no/such/key=1", "unknown key"),
        (KnowledgeSettings, "LING_ZENOH_CONFIG_OVERRIDE", 'mode="mesh"', "mode="),
    ],
)
def test_a_bad_value_is_named_with_what_is_allowed(
    ling_env: Env, model: type[Settings], variable: str, value: str, said: str
) -> None:
    ling_env(**{variable: value})
    with pytest.raises(SettingsError) as raised:
        load(model)
    message = str(raised.value)
    assert message.startswith(f"{variable}={value!r}: ") and said in message
    assert "\n" not in message


def test_a_misspelt_bus_variable_is_named_and_other_variables_are_ignored(
    ling_env: Env,
) -> None:
    ling_env(LING_TRAINER="alice", LING_ZENOH_CONECT="tcp/127.0.0.1:7447")
    with pytest.raises(SettingsError, match="LING_ZENOH_CONECT is not a setting; the bus's are"):
        load(LearnerSettings)
    ling_env(LING_ZENOH_CONECT="")
    assert load(LearnerSettings).zenoh.connect == ()


def test_reading_settings_makes_nothing(
    ling_env: Env, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    ling_env(LING_KNOWLEDGE_DB=str(tmp_path / "deep" / "knowledge.db"))
    load(KnowledgeSettings)
    load(LearnerSettings)
    assert list(tmp_path.iterdir()) == []


def test_every_variable_has_a_meaning_and_the_help_lists_them() -> None:
    for model in SERVICES:
        found = variables(model)
        names = [v.name for v in found]
        assert len(names) == len(set(names)) and all(n.startswith("LING_") for n in names)
        assert all(v.meaning and v.allowed for v in found), model
        assert {"LING_LOG_LEVEL", "LING_ZENOH_CONFIG", "LING_ZENOH_CONFIG_OVERRIDE"} <= set(names)
        shown = help_text(model, "``python -m x``: a service.")
        assert shown.startswith("``python -m x``: a service.")
        assert all(f"`{name}`" in shown for name in names)
    assert "LING_GRPC_ADDRESS" not in {v.name for v in variables(RobotAdapterSettings)}
    top_p = next(v for v in variables(LearnerSettings) if v.name == "LING_LEARNER_TOP_P")
    assert (top_p.default, top_p.allowed) == ("5", "an integer, 0 to 20")


def test_the_docs_tables_are_those_of_the_models() -> None:
    documented: set[str] = set()
    for doc in sorted((ROOT / "docs").glob("*.md")):
        text = doc.read_text(encoding="utf-8")
        assert render(text) == text, f"{doc.name} is stale: run make docs"
        documented |= set(models_in(text))
    wanted = {f"{m.__module__}:{m.__name__}" for m in SERVICES} | {"ling.settings:ServiceSettings"}
    assert wanted <= documented


def test_the_docs_command_rewrites_a_stale_table_and_check_says_so(tmp_path: Path) -> None:
    doc = tmp_path / "page.md"
    doc.write_text(
        "# page\n<!-- settings: translator.config:TranslatorSettings -->\n"
        "STALE\n<!-- /settings -->\n"
    )
    assert docs_main(["--check", str(doc)]) == 1
    assert "STALE" in doc.read_text()
    assert docs_main([str(doc)]) == 0
    assert "`LING_TRANSLATOR_TOP_K`" in doc.read_text() and "STALE" not in doc.read_text()
    assert docs_main(["--check", str(doc)]) == 0


# --- the Zenoh config: file, overrides, then mode and endpoints ------------------------------


def test_without_a_file_the_defaults_are_peer_without_multicast(ling_env: Env) -> None:
    conf = zenoh_config(BusConfig.from_env(), None)
    assert get(conf, "mode") == "peer"
    assert get(conf, "scouting/multicast/enabled") is False
    assert get(conf, "listen/endpoints") == []  # Zenoh's peer would listen on every interface


def test_overrides_apply_on_the_file_and_mode_and_endpoints_last(
    ling_env: Env, tmp_path: Path
) -> None:
    file = tmp_path / "zenoh.json5"
    file.write_text(
        "{ mode: 'router', // a comment, as JSON5 allows\n"
        "  listen: { endpoints: ['tcp/127.0.0.1:7001'] },\n"
        "  scouting: { multicast: { enabled: true } } }"
    )
    ling_env(LING_ZENOH_CONFIG=str(file))
    conf = zenoh_config(BusConfig.from_env(), None)
    assert get(conf, "mode") == "router"  # the file's, not our default
    assert get(conf, "scouting/multicast/enabled") is True
    assert get(conf, "listen/endpoints") == ["tcp/127.0.0.1:7001"]
    ling_env(
        LING_ZENOH_CONFIG_OVERRIDE=(
            "listen/endpoints=['tcp/127.0.0.1:7002'] ; scouting/multicast/enabled=false;"
            "transport/link/tx/lease=20000"
        )
    )
    conf = zenoh_config(BusConfig.from_env(), None)
    assert get(conf, "mode") == "router"
    assert get(conf, "listen/endpoints") == ["tcp/127.0.0.1:7002"]
    assert get(conf, "scouting/multicast/enabled") is False
    assert get(conf, "transport/link/tx/lease") == 20000
    ling_env(LING_ZENOH_MODE="client", LING_ZENOH_LISTEN="tcp/127.0.0.1:7003")
    conf = zenoh_config(BusConfig.from_env(), None)
    assert get(conf, "mode") == "client"
    assert get(conf, "listen/endpoints") == ["tcp/127.0.0.1:7003"]


def test_a_bus_config_made_in_code_sets_only_what_it_names() -> None:
    conf = zenoh_config(BusConfig(connect=("tcp/127.0.0.1:7004",)), None)
    assert get(conf, "mode") == "peer"
    assert get(conf, "connect/endpoints") == ["tcp/127.0.0.1:7004"]


CREDENTIALS = pki.Credentials(Path("/pki/ca.crt"), Path("/pki/me.crt"), Path("/pki/me.key"))


def test_with_credentials_the_bus_is_mutual_tls_only() -> None:
    conf = zenoh_config(BusConfig(mode="client", connect=("tls/127.0.0.1:7005",)), CREDENTIALS)
    assert get(conf, "transport/link/protocols") == ["tls"]
    tls = {key: get(conf, f"transport/link/tls/{key}") for key in TLS_KEYS}
    assert tls == {
        "root_ca_certificate": "/pki/ca.crt",
        "listen_certificate": "/pki/me.crt",
        "listen_private_key": "/pki/me.key",
        "connect_certificate": "/pki/me.crt",
        "connect_private_key": "/pki/me.key",
        "enable_mtls": True,
        "verify_name_on_connect": True,
    }
    assert get(conf, "listen/endpoints") == []


def test_with_credentials_a_plain_endpoint_names_the_variable_that_set_it(
    ling_env: Env, tmp_path: Path
) -> None:
    ling_env(LING_ZENOH_CONNECT="tls/127.0.0.1:7006,tcp/127.0.0.1:7007")
    with pytest.raises(SettingsError, match=re.escape("LING_ZENOH_CONNECT: tcp/127.0.0.1:7007 is")):
        zenoh_config(BusConfig.from_env(), CREDENTIALS)
    ling_env(LING_ZENOH_CONNECT="", LING_ZENOH_CONFIG_OVERRIDE="listen/endpoints=['tcp/[::]:0']")
    with pytest.raises(SettingsError, match="LING_ZENOH_CONFIG_OVERRIDE: tcp/"):
        zenoh_config(BusConfig.from_env(), CREDENTIALS)
    file = tmp_path / "zenoh.json5"
    file.write_text("{ mode: 'client', connect: { endpoints: ['tcp/127.0.0.1:7008'] } }")
    ling_env(LING_ZENOH_CONFIG_OVERRIDE="", LING_ZENOH_CONFIG=str(file))
    with pytest.raises(SettingsError, match=re.escape(f"LING_ZENOH_CONFIG ({file}): tcp/")):
        zenoh_config(BusConfig.from_env(), CREDENTIALS)
    # A file without endpoints of its own: Zenoh's per-mode defaults count for the mode only.
    file.write_text("{ mode: 'client' }")
    ling_env(LING_ZENOH_CONNECT="tls/127.0.0.1:7009")
    assert get(zenoh_config(BusConfig.from_env(), CREDENTIALS), "connect/endpoints") == [
        "tls/127.0.0.1:7009"
    ]
    assert zenoh_config(BusConfig.from_env(), None)  # insecure: plain TCP is fine


def test_a_robot_shows_a_certificate_of_its_own(ling_env: Env, tmp_path: Path) -> None:
    ling_env(LING_ROBOT_ID="kuri-3", LING_PKI_DIR=str(tmp_path))
    settings = load(RobotAdapterSettings)
    assert settings.identity == "robot-adapter/kuri-3"
    assert settings.credentials == pki.credentials(tmp_path, "robot-adapter/kuri-3")
    assert settings.instance == "kuri-3"  # its liveliness token: ling/v1/alive/robot-adapter/kuri-3
