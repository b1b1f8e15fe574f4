"""The robot-adapter service as its own process on real Zenoh: contract, camera, shutdown."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import zenoh

from ling.bus import PROTOBUF, alive_key, robot_key
from ling.healthcheck import alive
from ling.robot.v1 import robot_pb2
from ling.waiting import poll
from ling_tools.robot_contract import check_robot

from .conftest import start_service, stop_service, wait_for_reply

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("body", ["pybullet", "grid"])
def test_service_keeps_the_contract_and_stops_cleanly(
    body: str, endpoint: str, client_session: zenoh.Session, tmp_path: Path
) -> None:
    # The test session listens; the service connects to it as any robot joins a fleet.
    log = tmp_path / "robot-adapter.log"
    process = start_service(
        "robot_adapter",
        {
            "LING_ROBOT_ID": "kuri-3",
            "LING_ROBOT_BODY": body,
            "LING_START_CELL": "1,2",
            "LING_ZENOH_CONNECT": endpoint,
            "LING_STATE_PERIOD": "0.5",
        },
        log,
    )
    try:
        env = robot_pb2.Environment.FromString(
            wait_for_reply(client_session, robot_key("kuri-3", "env"), process, log)
        )
        assert env.name == "living_room" and env.width == 4
        assert check_robot(client_session, "kuri-3", timeout=20.0) == []
        camera = list(client_session.get(robot_key("kuri-3", "camera"), timeout=20.0))
        assert len(camera) == 1
        if body == "pybullet":
            assert camera[0].ok is not None
            assert camera[0].ok.payload.to_bytes().startswith(b"\x89PNG")
        else:
            assert camera[0].err is not None
            assert "no camera" in camera[0].err.payload.to_string()
        alive = list(client_session.liveliness().get("ling/v1/alive/robot-adapter/*", timeout=5.0))
        assert [str(r.ok.key_expr) for r in alive if r.ok] == ["ling/v1/alive/robot-adapter/kuri-3"]
        results = client_session.declare_subscriber(robot_key("kuri-3", "result"))
        client_session.put(
            robot_key("kuri-3", "action"), b"\xff\xff not protobuf", encoding=PROTOBUF
        )
        sample = poll(lambda _: results.handler.try_recv(), 10, interval=0.02)
        assert sample is not None, "no result for a malformed command"
        refused = robot_pb2.ActionResult.FromString(sample.payload.to_bytes())
        assert refused.status == robot_pb2.ACTION_STATUS_REFUSED
        assert "not an ActionCommand" in refused.reason
    finally:
        code = stop_service(process)
    assert code == 0, log.read_text()
    text = log.read_text()
    assert "robot kuri-3 ready in living_room at cell (1, 2)" in text
    assert "robot-adapter [robot_id=kuri-3] ling.service: stopping" in text
    assert "Traceback" not in text


def test_bad_configuration_exits_with_a_clear_message(tmp_path: Path) -> None:
    log = tmp_path / "robot-adapter.log"
    process = start_service("robot_adapter", {"LING_START_CELL": "9,9"}, log)
    assert process.wait(timeout=30) == 2
    assert "bad configuration" in log.read_text() and "outside" in log.read_text()


def test_json_logs_carry_the_service_and_the_robot(
    endpoint: str, client_session: zenoh.Session, tmp_path: Path
) -> None:
    log = tmp_path / "robot-adapter.log"
    process = start_service(
        "robot_adapter",
        {
            "LING_ROBOT_ID": "kuri-4",
            "LING_ROBOT_BODY": "grid",
            "LING_ZENOH_CONNECT": endpoint,
            "LING_LOG_FORMAT": "json",
        },
        log,
    )
    try:
        wait_for_reply(client_session, robot_key("kuri-4", "env"), process, log)
        # Up once its token is there: a signal before that stops the start instead.
        assert alive(client_session, alive_key("robot-adapter", "kuri-4"), timeout=30)
    finally:
        assert stop_service(process) == 0, log.read_text()
    lines = [json.loads(line) for line in log.read_text().splitlines()]
    messages = {line["message"] for line in lines}
    assert "stopping" in messages
    ready = "robot kuri-4 ready in living_room at cell (0, 0), boot "  # and its boot id
    assert any(message.startswith(ready) for message in messages), messages
    for line in lines:
        assert {"time", "level", "logger", "message"} <= set(line)
        assert (line["service"], line["robot_id"]) == ("robot-adapter", "kuri-4")
