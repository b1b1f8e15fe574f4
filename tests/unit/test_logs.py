"""One logging setup: JSON or text lines that carry the service and the context's fields."""

from __future__ import annotations

import json
import logging
import threading

import pytest

from ling.logs import log_context, setup_logging

pytestmark = pytest.mark.usefixtures("keep_root_logging")


def test_json_lines_carry_the_service_the_process_fields_and_the_context(
    capsys: pytest.CaptureFixture[str],
) -> None:
    setup_logging("learner", "INFO", "json", {"robot_id": "kuri-1"})
    log = logging.getLogger("learner.manager")
    log.info("plain %d", 1)
    with log_context(session_id="s-1", trainer="alice"):
        log.warning("inside")
        with log_context(robot_id="kuri-2"):
            log.error("nested")
    log.debug("below the level")
    try:
        raise RuntimeError("boom")
    except RuntimeError:
        log.exception("failed")
    lines = [json.loads(line) for line in capsys.readouterr().err.splitlines()]
    assert [(line["level"], line["message"]) for line in lines] == [
        ("INFO", "plain 1"),
        ("WARNING", "inside"),
        ("ERROR", "nested"),
        ("ERROR", "failed"),
    ]
    assert all(
        line["service"] == "learner" and line["logger"] == "learner.manager" for line in lines
    )
    assert "session_id" not in lines[0] and lines[0]["robot_id"] == "kuri-1"
    assert (lines[1]["session_id"], lines[1]["trainer"], lines[1]["robot_id"]) == (
        "s-1",
        "alice",
        "kuri-1",
    )
    assert lines[2]["robot_id"] == "kuri-2" and "session_id" not in lines[3]
    assert "RuntimeError: boom" in lines[3]["exception"]
    assert lines[0]["time"].endswith("+00:00")


def test_text_lines_name_the_service_and_the_fields(capsys: pytest.CaptureFixture[str]) -> None:
    setup_logging("translator", "DEBUG", "text")
    log = logging.getLogger("translator.bus")
    log.debug("alone")
    with log_context(robot_id="kuri-1"):
        log.info("with a robot")
    first, second = capsys.readouterr().err.splitlines()
    assert first.endswith(" DEBUG translator translator.bus: alone")
    assert second.endswith(" INFO translator [robot_id=kuri-1] translator.bus: with a robot")


def test_a_thread_starts_without_the_context_of_its_creator(
    capsys: pytest.CaptureFixture[str],
) -> None:
    setup_logging("learner", "INFO", "json")
    log = logging.getLogger("learner")
    with log_context(session_id="s-1"):
        thread = threading.Thread(target=lambda: log.info("from a thread"))
        thread.start()
        thread.join()
    (line,) = [json.loads(line) for line in capsys.readouterr().err.splitlines()]
    assert "session_id" not in line


def test_only_the_known_fields_may_be_given() -> None:
    with pytest.raises(ValueError, match="robot_id, session_id, trainer"), log_context(robot="x"):
        pass
