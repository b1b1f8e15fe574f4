"""The translator knows what it does not know: places the environment lacks (translator.unknown)."""

from __future__ import annotations

import pytest
import torch

from ling.translator.v1 import translator_pb2
from translator.corpus import corpus
from translator.engine import Translator
from translator.model import ModelConfig, Seq2Seq
from translator.served import ServedModel
from translator.servicer import translate
from translator.training import vocabularies
from translator.unknown import unknown_places

KNOWN = {"go", "to", "the", "then", "never", "touch", "and", "please", "hey", "p0", "p1", "door"}
ROOM = ["fridge", "charger", "oven", "table", "window"]


@pytest.mark.parametrize(
    ("lifted", "unknown"),
    [
        ("go to the bathroom", ["bathroom"]),
        ("go to the garage then the p0", ["garage"]),  # partly known: not shortened
        ("go to the washing machine and the sink", ["washing machine", "sink"]),
        ("never touch the lamp and the lamp", ["lamp"]),
        ("go to the p0", []),
        ("hey buddy go to the p0 please", []),  # unknown, but nowhere a place is named
        ("go to the p0 the whole time", []),  # a place's position, but no place (NOT_PLACES)
        ("go to the p0 2 times", []),
        ("go to the kitchen p0", []),  # a place it has, described
        ("go to the p0 quickly", []),  # after a place, not where one is named
        ("i need you to hit the p0", []),  # "to" before a verb and its place
        ("go to bathroom then the p0", ["bathroom"]),
        ("go to the big red barn then the p0", ["big red barn"]),
        ("go to the door then the p0", ["door"]),  # a word the model knows, a home's place
    ],
)
def test_unknown_words_where_a_place_is_named_are_unknown_places(
    lifted: str, unknown: list[str]
) -> None:
    assert unknown_places(lifted.split(), KNOWN) == unknown


@pytest.fixture(scope="module")
def served() -> ServedModel:
    source, target = vocabularies(corpus())
    torch.manual_seed(0)
    model = Seq2Seq(ModelConfig(len(source), len(target), embedding=16, hidden=32))
    model.link(source, target)
    return ServedModel(Translator([model], source, target, {"version": 3}))


def answer(
    served: ServedModel, text: str, places: list[str] = ROOM
) -> translator_pb2.TranslateResponse:
    request = translator_pb2.TranslateRequest(text=text, propositions=places, top_k=3)
    return translate(served, request, 5)


@pytest.mark.parametrize(
    ("text", "unknown"),
    [
        ("go to the bathroom", ["bathroom"]),
        ("Go to the Garage, then the fridge", ["garage"]),
        ("visit the garage, fridge and oven", ["garage"]),  # a list, not a fridge described
        ("go to the sofa", ["sofa"]),  # the living room has no couch
        ("never touch the lamp", ["lamp"]),  # "never" is a cue of blame, but a lamp is acted on
        ("ok, now go near the bathtub", ["bathtub"]),  # and "ok" one of praise
        ("keep avoiding the stairs", ["stairs"]),  # "keep" too, and a verb in any form
    ],
)
def test_an_instruction_naming_an_unknown_place_gets_that_answer_and_no_formula(
    served: ServedModel, text: str, unknown: list[str]
) -> None:
    response = answer(served, text)
    assert response.status == translator_pb2.TRANSLATION_STATUS_UNKNOWN_PLACE
    assert list(response.unknown_places) == unknown
    assert not response.candidates
    assert response.kind == translator_pb2.UTTERANCE_KIND_INSTRUCTION
    assert response.model_version == 3


def test_known_places_praise_and_no_environment_are_translated(served: ServedModel) -> None:
    for response in (
        answer(served, "go to the fridge then the kitchen island"),
        answer(served, "go to the windw"),  # a typo of a place it has
        answer(served, "no, not the bathroom"),  # blame: the place does not matter
        answer(served, "good job with the dishes"),  # praise: nothing to go to
        answer(served, "go to the bathroom", []),  # any place the model knows: nothing to check
    ):
        assert response.status == translator_pb2.TRANSLATION_STATUS_OK
        assert not response.unknown_places
