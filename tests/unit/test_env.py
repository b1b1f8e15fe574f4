"""Environments exactly as docs/design.md has them, loading from files, and validation."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ling.env import (
    BUILTIN,
    CLIFF,
    GRID5,
    LIVING_ROOM,
    Action,
    EnvironmentSpecError,
    environment,
    to_dict,
)


def test_living_room() -> None:
    assert (LIVING_ROOM.width, LIVING_ROOM.height, LIVING_ROOM.cell_size) == (4, 5, (0.44, 0.61))
    assert LIVING_ROOM.label((0, 0)) == {"fridge"}
    assert LIVING_ROOM.label((3, 0)) == {"charger"}
    assert LIVING_ROOM.propositions["oven"] == {(0, 3), (0, 4)}
    assert LIVING_ROOM.label((1, 3)) == {"table"}
    assert LIVING_ROOM.propositions["window"] == {(1, 4), (2, 4)}
    assert LIVING_ROOM.label((2, 2)) == frozenset()


def test_grid5_and_cliff() -> None:
    assert GRID5.propositions == {
        "table": {(1, 3)},
        "chair": {(2, 1)},
        "charger": {(4, 0)},
        "fridge": {(4, 4)},
    }
    assert (CLIFF.width, CLIFF.height, CLIFF.start) == (8, 5, (0, 0))
    assert CLIFF.terminals == {(7, 0)}
    assert CLIFF.rewards[(7, 0)] == 5.0
    assert all(CLIFF.rewards[(x, 0)] == -1.0 for x in range(1, 7))


def test_moves_off_the_grid_stay_in_place() -> None:
    assert GRID5.move((0, 0), Action.LEFT) == (0, 0)
    assert GRID5.move((0, 0), Action.DOWN) == (0, 0)
    assert GRID5.move((4, 4), Action.UP) == (4, 4)
    assert GRID5.move((2, 2), Action.UP) == (2, 3)
    assert GRID5.move((2, 2), Action.STAY) == (2, 2)


def test_by_name_and_from_file(tmp_path: Path) -> None:
    for name, env in BUILTIN.items():
        assert environment(name) is env
        path = tmp_path / f"{name}.json"
        path.write_text(json.dumps(to_dict(env)))
        assert environment(path) == env


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"width": 0}, "width must be a positive integer"),
        ({"continuation": 1.0}, "continuation"),
        ({"propositions": {"Fridge": [[0, 0]]}}, "not a valid proposition name"),
        ({"propositions": {"true": [[0, 0]]}}, "not a valid proposition name"),
        ({"propositions": {"fridge": [[9, 9]]}}, "outside"),
        ({"propositions": {"fridge": []}}, "holds in no cell"),
        ({"propositions": {"fridge": [[0]]}}, "pair of integers"),
        ({"colour": "red"}, "unknown environment fields"),
        ({"cell_size": [0.4, -1]}, "cell_size"),
    ],
)
def test_invalid_descriptions_are_refused(
    tmp_path: Path, change: dict[str, object], message: str
) -> None:
    data = {**to_dict(GRID5), **change}
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(EnvironmentSpecError, match=message):
        environment(path)


def test_unknown_name_and_unreadable_file(tmp_path: Path) -> None:
    with pytest.raises(EnvironmentSpecError, match="not one of cliff, grid5, living_room"):
        environment("kitchen")
    broken = tmp_path / "broken.json"
    broken.write_text("{not json")
    with pytest.raises(EnvironmentSpecError, match="cannot read"):
        environment(broken)
