"""The grid body and the service's settings."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from ling.env import LIVING_ROOM, Action
from ling.settings import SettingsError, load
from robot_adapter.body import GridBody, NoCamera, Status
from robot_adapter.config import RobotAdapterSettings


def test_grid_body_moves_and_blocks_at_edges() -> None:
    body = GridBody(LIVING_ROOM, (0, 0))
    assert body.execute(Action.LEFT).status == Status.BLOCKED
    assert body.cell() == (0, 0)
    assert body.execute(Action.UP).status == Status.DONE
    assert body.cell() == (0, 1)
    assert body.pose().x == pytest.approx(0.22) and body.pose().y == pytest.approx(0.915)
    with pytest.raises(NoCamera):
        body.camera_png(10, 10)


def test_settings_defaults_and_errors(ling_env: Callable[..., None]) -> None:
    settings = load(RobotAdapterSettings)
    assert (
        settings.robot_id,
        settings.environment.name,
        settings.robot_body,
        settings.start,
        settings.instance,
        settings.log_fields,
    ) == ("kuri-1", "living_room", "pybullet", (0, 0), "kuri-1", {"robot_id": "kuri-1"})
    ling_env(LING_START_CELL="2,3", LING_ROBOT_BODY="grid", LING_ENVIRONMENT="grid5")
    settings = load(RobotAdapterSettings)
    assert (settings.start, settings.environment.name) == ((2, 3), "grid5")
    for bad, message in [
        ({"LING_ROBOT_ID": "a/b"}, "LING_ROBOT_ID='a/b': must not contain any of"),
        ({"LING_ROBOT_BODY": "wheels"}, "LING_ROBOT_BODY='wheels'.*pybullet \\| grid"),
        ({"LING_START_CELL": "9,9"}, "LING_START_CELL='9,9': cell \\(9, 9\\) is outside"),
        ({"LING_START_CELL": "x"}, "LING_START_CELL='x': must be x,y"),
        ({"LING_ENVIRONMENT": "moon"}, "LING_ENVIRONMENT='moon': no environment"),
        ({"LING_QUEUE_LIMIT": "0"}, "LING_QUEUE_LIMIT='0'.*>= 1"),
        ({"LING_ZENOH_MODE": "mesh"}, "LING_ZENOH_MODE='mesh'"),
    ]:
        ling_env(**{"LING_START_CELL": "", "LING_ROBOT_BODY": "", "LING_ENVIRONMENT": "", **bad})
        with pytest.raises(SettingsError, match=message):
            load(RobotAdapterSettings)
