"""``python -m ling.healthcheck`` against a real gRPC health service and real Zenoh tokens."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
from collections.abc import Iterator, Mapping
from concurrent import futures
from pathlib import Path

import grpc
import pytest
import zenoh
from grpc_health.v1 import health, health_pb2, health_pb2_grpc

from ling.bus import BusConfig, alive_key, open_session
from ling.healthcheck import Alive, alive, grpc_serving
from ling.security import pki
from ling.security.transport import server_credentials
from ling.waiting import wait_until
from ling_tools.launcher import free_port

ROUTER_CONFIG = Path(__file__).resolve().parents[2] / "deploy" / "zenoh" / "router.json5"
STOPPED = "ling.v1.Stopped"


def healthcheck(*args: str, environ: Mapping[str, str] | None = None) -> tuple[int, str]:
    """Run the module as a container would; its exit status and stderr."""
    done = subprocess.run(
        [sys.executable, "-m", "ling.healthcheck", *args],
        env={**os.environ, **(environ or {})},
        capture_output=True,
        text=True,
        timeout=60,
    )
    return done.returncode, done.stderr


@pytest.fixture(scope="module")
def health_server(fleet_pki: Path) -> Iterator[str]:
    """A gRPC server whose whole is SERVING and whose service ``ling.v1.Stopped`` is not,
    over mutual TLS with a service's certificate, as the fleet's servers are."""
    server = grpc.server(futures.ThreadPoolExecutor(max_workers=2))
    servicer = health.HealthServicer()
    health_pb2_grpc.add_HealthServicer_to_server(servicer, server)
    secure = server_credentials(pki.credentials(fleet_pki, "knowledge"))
    port = server.add_secure_port("127.0.0.1:0", secure)
    servicer.set("", health_pb2.HealthCheckResponse.SERVING)
    servicer.set(STOPPED, health_pb2.HealthCheckResponse.NOT_SERVING)
    server.start()
    yield f"127.0.0.1:{port}"
    server.stop(grace=None).wait()


@pytest.fixture
def nothing_listening(endpoint: str) -> str:
    """A loopback address with a free port (the fixture's Zenoh endpoint, unused)."""
    return endpoint.removeprefix("tls/")


def test_grpc_serving(health_server: str, nothing_listening: str, fleet_pki: Path) -> None:
    operator = pki.credentials(fleet_pki, "operator")
    assert grpc_serving(health_server, credentials=operator)
    assert not grpc_serving(health_server)  # plaintext: refused
    assert not grpc_serving(health_server, STOPPED, credentials=operator)
    assert not grpc_serving(health_server, "ling.v1.Unknown", credentials=operator)
    assert not grpc_serving(nothing_listening, timeout=1.0, credentials=operator)


def test_grpc_command(health_server: str, nothing_listening: str) -> None:
    assert healthcheck("grpc", health_server) == (0, "")  # as the operator, from LING_PKI_DIR
    code, err = healthcheck("grpc", health_server, environ={"LING_INSECURE": "true"})
    assert code == 1 and "UNAVAILABLE" in err  # a plaintext probe is refused
    as_service = {"LING_PROBE_IDENTITY": "knowledge"}  # in a service's container
    assert healthcheck("grpc", health_server, environ=as_service)[0] == 0

    code, err = healthcheck("grpc", health_server, STOPPED)
    assert code == 1
    assert err.count("\n") == 1 and "NOT_SERVING" in err

    code, err = healthcheck("grpc", health_server, "ling.v1.Unknown")
    assert code == 1 and "does not know the service" in err

    code, err = healthcheck("grpc", nothing_listening, "--timeout", "1")
    assert code == 1
    assert err.count("\n") == 1 and nothing_listening in err and "UNAVAILABLE" in err


def test_help_and_bad_usage() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "ling.healthcheck", "--help"], capture_output=True, text=True
    )
    assert done.returncode == 0
    assert "grpc ADDRESS [SERVICE]" in done.stdout and "alive SERVICE/INSTANCE" in done.stdout
    assert healthcheck("ping")[0] == 1
    code, err = healthcheck("alive", "robot-adapter")
    assert code == 1 and "SERVICE/INSTANCE" in err


def test_alive(server_session: zenoh.Session, client_session: zenoh.Session) -> None:
    key = alive_key("robot-adapter", "kuri-7")
    assert not alive(client_session, key, timeout=0.5)
    token = server_session.liveliness().declare_token(key)
    try:
        assert alive(client_session, key, timeout=5.0)
        assert not alive(client_session, alive_key("robot-adapter", "kuri-8"), timeout=0.5)
    finally:
        token.undeclare()


def test_a_token_declared_while_waiting_is_heard_and_its_end_too(
    server_session: zenoh.Session, client_session: zenoh.Session
) -> None:
    key = alive_key("robot-adapter", "kuri-7")
    tokens: list[zenoh.LivelinessToken] = []
    heard = Alive(client_session, "ling/v1/alive/robot-adapter/*")
    try:
        assert not heard.wait(0.3)
        later = threading.Timer(
            0.3, lambda: tokens.append(server_session.liveliness().declare_token(key))
        )
        later.start()
        assert heard.wait(10.0) and heard.tokens() == [key]
        later.join()
        tokens[0].undeclare()
        assert wait_until(lambda: heard.tokens() == [], 10.0)
    finally:
        heard.close()


def test_alive_command(server_session: zenoh.Session, endpoint: str) -> None:
    bus = {"LING_ZENOH_CONNECT": endpoint}
    with server_session.liveliness().declare_token(alive_key("robot-adapter", "kuri-7")):
        assert healthcheck("alive", "robot-adapter/kuri-7", environ=bus) == (0, "")
        code, err = healthcheck("alive", "robot-adapter/kuri-8", "--timeout", "1", environ=bus)
        assert code == 1
        key = alive_key("robot-adapter", "kuri-8")
        assert err == f"unhealthy: no liveliness token {key} within 1.0 s\n"


def test_alive_through_the_deployed_router(fleet_pki: Path) -> None:
    """The deployments' topology: robot and health check are clients of a zenohd-like router
    that runs deploy/zenoh/router.json5 (its files and listen endpoint moved to this test's),
    over mutual TLS; the check runs as the robot, as the containers run it, and the router's
    access control keeps another robot from seeing it."""
    port = free_port()
    text = ROUTER_CONFIG.read_text().replace("/etc/zenoh/pki", str(fleet_pki))
    config = zenoh.Config.from_json5(text)
    assert json.loads(config.get_json("mode")) == "router"
    config.insert_json5("listen/endpoints", json.dumps([f"tls/127.0.0.1:{port}"]))
    endpoint = f"tls/localhost:{port}"
    client = BusConfig(mode="client", connect=(endpoint,))

    def bus(name: str) -> dict[str, str]:
        own = pki.credentials(fleet_pki, name)
        return {
            "LING_ZENOH_MODE": "client",
            "LING_ZENOH_CONNECT": endpoint,
            "LING_TLS_CA": str(own.ca),
            "LING_TLS_CERT": str(own.cert),
            "LING_TLS_KEY": str(own.key),
            "LING_PROBE_IDENTITY": name,
        }

    kuri_1, kuri_2 = (pki.robot_identity(r) for r in ("kuri-1", "kuri-2"))
    with zenoh.open(config), open_session(client, pki.credentials(fleet_pki, kuri_1)) as robot:
        with robot.liveliness().declare_token(alive_key("robot-adapter", "kuri-1")):
            assert healthcheck("alive", kuri_1, environ=bus(kuri_1)) == (0, "")
            code, err = healthcheck("alive", kuri_1, "--timeout", "1", environ=bus(kuri_2))
            assert code == 1 and "no liveliness token" in err
        code, err = healthcheck("alive", kuri_1, "--timeout", "1", environ=bus(kuri_1))
        assert code == 1 and "no liveliness token" in err
    code, err = healthcheck("alive", kuri_1, environ=bus(kuri_1))
    assert code == 1 and err.startswith("unhealthy: ") and err.count("\n") == 1
