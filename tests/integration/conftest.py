"""Fixtures for tests that use the bus: free loopback ports, sessions, service processes."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Iterator, Mapping
from pathlib import Path

import pytest
import zenoh

from ling.bus import BusConfig, open_session
from ling.healthcheck import grpc_problem
from ling.launcher import free_port


@pytest.fixture
def endpoint() -> str:
    return f"tcp/127.0.0.1:{free_port()}"


@pytest.fixture
def server_session(endpoint: str) -> Iterator[zenoh.Session]:
    with open_session(BusConfig(listen=(endpoint,))) as session:
        yield session


@pytest.fixture
def client_session(endpoint: str, server_session: zenoh.Session) -> Iterator[zenoh.Session]:
    with open_session(BusConfig(connect=(endpoint,))) as session:
        yield session


def start_service(module: str, environ: Mapping[str, str], log: Path) -> subprocess.Popen[bytes]:
    """Start ``python -m module`` with extra environment variables, its output in ``log``."""
    handle = log.open("wb")
    return subprocess.Popen(
        [sys.executable, "-m", module],
        env={**os.environ, **environ},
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
    deadline = time.monotonic() + deadline_s
    while time.monotonic() < deadline:
        if process.poll() is not None:
            pytest.fail(f"service exited with {process.returncode}:\n{log.read_text()}")
        for reply in session.get(key, timeout=1.0):
            if reply.ok is not None:
                return reply.ok.payload.to_bytes()
    pytest.fail(f"no answer on {key} within {deadline_s} s:\n{log.read_text()}")


def wait_serving(
    address: str,
    process: subprocess.Popen[bytes],
    log: Path,
    service: str = "",
    deadline_s: float = 60.0,
) -> None:
    """Ask grpc.health.v1 until ``service`` serves; fail if the process dies or time runs out."""
    deadline = time.monotonic() + deadline_s
    while (problem := grpc_problem(address, service, timeout=1.0)) is not None:
        if process.poll() is not None:
            pytest.fail(f"service exited with {process.returncode}:\n{log.read_text()}")
        if time.monotonic() > deadline:
            pytest.fail(f"not serving within {deadline_s} s ({problem}):\n{log.read_text()}")
        time.sleep(0.1)


def stop_service(process: subprocess.Popen[bytes], timeout: float = 20.0) -> int:
    process.terminate()
    try:
        return process.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        process.kill()
        raise
