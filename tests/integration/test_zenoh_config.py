"""Sessions configured by a Zenoh config file alone (``LING_ZENOH_CONFIG``) find each other."""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path

import pytest
import zenoh

from ling.bus import BusConfig, ask, open_session, robot_key, serve_channel
from ling_tools.launcher import free_port

from .conftest import start_service, stop_service, wait_for_reply

Env = Callable[..., None]


def config_file(folder: Path, name: str, side: str, endpoint: str) -> Path:
    """A peer's JSON5 config that listens on or connects to ``endpoint``, nothing else (without
    its listen endpoints Zenoh's peer would listen on tcp/[::]:0, which a secure service
    refuses)."""
    path = folder / f"{name}.json5"
    listen = "" if side == "listen" else "  listen: { endpoints: [] },\n"
    path.write_text(
        "{\n"
        "  mode: 'peer',\n"
        f"{listen}"
        f"  {side}: {{ endpoints: ['{endpoint}'] }},\n"
        "  scouting: { multicast: { enabled: false }, gossip: { enabled: false } },\n"
        "}\n"
    )
    return path


def test_two_sessions_configured_by_files_only_talk(ling_env: Env, tmp_path: Path) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    ling_env(LING_ZENOH_CONFIG=str(config_file(tmp_path, "server", "listen", endpoint)))
    server_bus = BusConfig.from_env()
    ling_env(LING_ZENOH_CONFIG=str(config_file(tmp_path, "client", "connect", endpoint)))
    client_bus = BusConfig.from_env()
    assert not server_bus.listen and not client_bus.connect  # the files say where
    with open_session(server_bus, None) as server, open_session(client_bus, None) as client:
        queryable = server.declare_queryable("test/config/echo")

        def answer(query: zenoh.Query) -> None:
            with query:
                query.reply("test/config/echo", b"pong")

        serve_channel(queryable.handler, answer, "test/config/echo", logging.getLogger(__name__))
        reply = ask(client, "test/config/echo", timeout=20)  # asks again until routed
        queryable.undeclare()
    assert reply is not None and reply.ok is not None
    assert reply.ok.payload.to_bytes() == b"pong"


@pytest.mark.slow
def test_a_service_joins_the_bus_by_its_config_file(
    server_session: zenoh.Session, endpoint: str, tmp_path: Path
) -> None:
    log = tmp_path / "robot-adapter.log"
    process = start_service(
        "robot_adapter",
        {
            "LING_ROBOT_ID": "kuri-4",
            "LING_ROBOT_BODY": "grid",
            "LING_ZENOH_CONFIG": str(config_file(tmp_path, "robot", "connect", endpoint)),
            "LING_ZENOH_CONFIG_OVERRIDE": "transport/link/tx/lease=5000",
        },
        log,
    )
    try:
        assert wait_for_reply(server_session, robot_key("kuri-4", "env"), process, log)
    finally:
        assert stop_service(process) == 0, log.read_text()
