"""Fixtures for tests that use the bus: free loopback ports, sessions, service processes."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator, Mapping
from pathlib import Path

import pytest
import zenoh

from ling.bus import BusConfig, open_session
from ling.healthcheck import grpc_problem
from ling.security import pki
from ling.settings import RedisTarget
from ling.waiting import poll
from ling_tools.launcher import free_port

REDIS_URL = "redis://127.0.0.1:6379/0"  # CI starts it; nothing is skipped when it is not


@pytest.fixture
def endpoint() -> str:
    """A free loopback port on the bus: TLS, as a secure service joins it."""
    return f"tls/127.0.0.1:{free_port()}"


@pytest.fixture
def server_session(endpoint: str) -> Iterator[zenoh.Session]:
    """A router listening on ``endpoint`` with the router's certificate, without access
    control: services started with ``endpoint`` connect to it with their own certificates, and
    it routes between them and ``client_session``."""
    with open_session(BusConfig(mode="router", listen=(endpoint,)), router()) as session:
        yield session


@pytest.fixture
def client_session(endpoint: str, server_session: zenoh.Session) -> Iterator[zenoh.Session]:
    """The test's client of ``server_session``: a router routes between its clients and peers,
    never between two peers (they would need to reach each other directly)."""
    with open_session(BusConfig(mode="client", connect=(endpoint,)), operator()) as session:
        yield session


def start_service(module: str, environ: Mapping[str, str], log: Path) -> subprocess.Popen[bytes]:
    """Start ``python -m module`` with extra environment variables, its output in ``log``; one
    that connects to the test's router does so as its client, as under ``ling up`` (two peers
    meet only where one listens)."""
    handle = log.open("wb")
    joins = {"LING_ZENOH_MODE": "client"} if "LING_ZENOH_CONNECT" in environ else {}
    return subprocess.Popen(
        [sys.executable, "-m", module],
        env={**os.environ, **joins, **environ},
        stdout=handle,
        stderr=subprocess.STDOUT,
    )


def wait_for_reply(
    session: zenoh.Session,
    key: str,
    process: subprocess.Popen[bytes],
    log: Path,
    deadline_s: float = 60.0,
) -> bytes:
    """Query ``key`` until it answers (the service is ready); fail if the process dies."""

    def answer(left: float) -> bytes | None:
        alive(process, log)
        for reply in session.get(key, timeout=min(1.0, max(left, 0.01))):
            if reply.ok is not None:
                return bytes(reply.ok.payload.to_bytes())
        return None

    found = poll(answer, deadline_s)
    if found is None:
        pytest.fail(f"no answer on {key} within {deadline_s} s:\n{log.read_text()}")
    return found


def wait_serving(
    address: str,
    process: subprocess.Popen[bytes],
    log: Path,
    service: str = "",
    deadline_s: float = 60.0,
) -> None:
    """Ask grpc.health.v1 until ``service`` serves; fail if the process dies or time runs out."""
    problem: str | None = None

    def serving(_: float) -> bool | None:
        nonlocal problem
        alive(process, log)
        problem = grpc_problem(address, service, timeout=1.0, credentials=operator())
        return True if problem is None else None

    if poll(serving, deadline_s) is None:
        pytest.fail(f"not serving within {deadline_s} s ({problem}):\n{log.read_text()}")


def router() -> pki.Credentials:
    """The test router's credentials: it serves, so it shows a certificate that may."""
    return pki.credentials(Path(os.environ["LING_PKI_DIR"]), pki.ROUTER)


def operator() -> pki.Credentials:
    """The test operator's credentials, from the run's PKI (tests/conftest.py)."""
    return pki.credentials(Path(os.environ["LING_PKI_DIR"]), "operator")


def alive(process: subprocess.Popen[bytes], log: Path) -> None:
    """Fail the test, with the service's log, if the service has exited."""
    if process.poll() is not None:
        pytest.fail(f"service exited with {process.returncode}:\n{log.read_text()}")


def stop_service(process: subprocess.Popen[bytes], timeout: float = 20.0) -> int:
    process.terminate()
    try:
        return process.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        process.kill()
        raise


@pytest.fixture(params=["redis", "cluster"])
def redis_target(request: pytest.FixtureRequest) -> RedisTarget:
    """The single Redis, then the cluster: a store's suite runs on both."""
    if request.param == "redis":
        return RedisTarget(REDIS_URL)
    target: RedisTarget = request.getfixturevalue("redis_cluster")
    return target
