"""Health tells the truth: knowledge on a Redis of the test's own says NOT_SERVING and withdraws
its liveliness token within a few check intervals of Redis stopping, and says SERVING with its
token back once Redis is back; one WARNING and one INFO say so."""

from __future__ import annotations

import socket
from pathlib import Path

import pytest
import zenoh

from ling.bus import alive_key
from ling.healthcheck import alive, grpc_problem
from ling.waiting import wait_until
from ling_tools.launcher import free_port

from .conftest import operator, start_service, stop_service, wait_serving
from .test_redis_auth import knowledge_url, redis_server

pytestmark = pytest.mark.slow
SERVICE = "ling.knowledge.v1.KnowledgeService"
INTERVAL_S = 0.3
#: A few check intervals, and the time to hear a token come or go.
NOTICED_S = 10.0


def test_knowledge_is_not_serving_and_unheard_while_its_redis_is_down(
    tmp_path: Path, endpoint: str, client_session: zenoh.Session
) -> None:
    port = free_port()
    address = f"127.0.0.1:{free_port()}"
    log = tmp_path / "knowledge.log"
    redis_args = ["--port", str(port)]
    with redis_server(tmp_path / "redis", redis_args):
        process = start_service(
            "knowledge",
            {
                "LING_GRPC_ADDRESS": address,
                "LING_ZENOH_CONNECT": endpoint,
                "LING_REDIS_URL": knowledge_url(port),
                "LING_HEALTH_INTERVAL": str(INTERVAL_S),
                "LING_HEALTH_TIMEOUT": "1",
            },
            log,
        )
        try:
            wait_serving(address, process, log, SERVICE, deadline_s=30)
        except BaseException:
            stop_service(process)
            raise
    token = alive_key("knowledge", f"{socket.gethostname()}-{process.pid}")

    def said() -> str:
        return grpc_problem(address, SERVICE, timeout=2.0, credentials=operator()) or "SERVING"

    try:
        assert wait_until(lambda: said() == f"{address} says {SERVICE} is NOT_SERVING", NOTICED_S)
        assert grpc_problem(address, "", 2.0, operator()) is not None  # the server's too
        assert wait_until(lambda: not alive(client_session, token, 0.5), NOTICED_S)
        with redis_server(tmp_path / "redis", redis_args):
            assert wait_until(lambda: said() == "SERVING", NOTICED_S), said()
            assert wait_until(lambda: alive(client_session, token, 0.5), NOTICED_S)
            code = stop_service(process)
    finally:
        if process.poll() is None:
            stop_service(process)
    text = log.read_text()
    assert code == 0, text
    checks = [line for line in text.splitlines() if " ling.checks: " in line]
    assert len(checks) == 2, text
    assert (
        "WARNING knowledge ling.checks: health check store failed: Unavailable: the " in (checks[0])
    )
    assert "Redis cannot be reached" in checks[0] and "NOT_SERVING until it passes" in checks[0]
    assert checks[1].endswith(
        "INFO knowledge ling.checks: health check store passes again; SERVING"
    )
    assert "Traceback" not in text and "kn0w" not in text  # no password either
