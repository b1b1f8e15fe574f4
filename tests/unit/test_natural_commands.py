"""The natural evaluation set (bench/data/natural_commands.jsonl) says what it claims to."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

from ling.env import environment
from ling.gltl.formula import propositions
from ling.gltl.parser import parse
from translator.lifting import words

DATA = Path(__file__).resolve().parents[2] / "bench" / "data" / "natural_commands.jsonl"
UNKNOWN = "unknown_place"
KINDS = {
    "visit",
    "sequence",
    "unordered",
    "avoid",
    "avoid_until",
    "avoid_sequence",
    "avoid_two",
    "visit_and_never",
    "stay_end",
    "stay",
    "patrol",
    "response",
    "wait_for",
    UNKNOWN,
}


def lines() -> list[dict[str, object]]:
    return [json.loads(line) for line in DATA.read_text().splitlines() if line.strip()]


def test_every_kind_is_there_often_enough_and_no_command_twice() -> None:
    data = lines()
    kinds = Counter(str(line["kind"]) for line in data)
    assert set(kinds) == KINDS
    assert min(kinds.values()) >= 15 and kinds[UNKNOWN] >= 40
    assert len(data) >= 300
    assert len({(line["env"], line["command"]) for line in data}) == len(data)


def test_formulas_name_only_their_environments_places() -> None:
    for line in lines():
        places = set(environment(str(line["env"])).propositions)
        if line["kind"] == UNKNOWN:
            unknown = [str(word) for word in line["unknown"]]  # type: ignore[attr-defined]
            assert unknown and not set(unknown) & places, line
            assert "formula" not in line, line
        else:
            named = propositions(parse(str(line["formula"])))
            assert named and named <= places, line
            assert str(line["command"]) and words(str(line["command"])), line
