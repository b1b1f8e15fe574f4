"""What people type becomes words the model and the environment know (translator.spelling)."""

from __future__ import annotations

import pytest

from translator.lifting import place_words, words
from translator.spelling import Speller, expand_contractions

VOCABULARY = [
    "never", "near", "go", "to", "the", "until", "without", "avoid", "touch", "p0", "not",
]  # fmt: skip
ROOM = place_words(["fridge", "window", "oven", "table", "charger"])


@pytest.mark.parametrize(
    ("typed", "written"),
    [
        ("Don't go to the oven", "do not go to the oven"),
        ("dont touch it", "do not touch it"),
        ("you can\u2019t go", "you can not go"),
        ("it wont stop", "it will not stop"),
        ("I'd like you by the window", "i would like you by the window"),
        ("let's go, it's the fridge's door", "let us go, it is the fridge door"),
        ("doesnt matter", "does not matter"),
        ("to the oven w/o the table, w/care", "to the oven without the table, with care"),
        ("table -> fridge\u2192chair --> oven", "table then fridge then chair then oven"),
        ("w/out the oven, w/o it", "without the oven, without it"),
    ],
)
def test_contractions_are_written_out(typed: str, written: str) -> None:
    assert expand_contractions(typed) == written


@pytest.mark.parametrize(
    ("typed", "meant"),
    [
        ("nevr go to the ovne", "never go to the oven"),  # a letter left out is likelier
        ("go to teh widnow", "go to the window"),  # swaps, even in a three-letter word
        ("go to the refridgerator", "go to the refrigerator"),  # a synonym of fridge
        ("go to the fridg untl", "go to the fridge until"),
        ("go to the frdige wihtout", "go to the fridge without"),
        ("avod the chrager", "avoid the charger"),
        ("nevar go to the oven", "never go to the oven"),  # "near" is as near: a negation wins
    ],
)
def test_a_word_one_error_away_from_a_known_one_is_corrected(typed: str, meant: str) -> None:
    assert Speller(VOCABULARY).correct(words(typed), ROOM) == words(meant)


@pytest.mark.parametrize(
    "typed",
    [
        "go to the couch",  # "touch" is one change away, but of the first letter
        "go to the bathroom",  # near no known word: an unknown place stays unknown
        "go to p0 twice",  # placeholders and numbers are no words to correct
        "go to the tub",  # three letters: only a swap is tried
        "go to the oven",  # a place of some environment: stays, to be found unknown where absent
        "write a note",  # a word of its own, not a misspelt "not"
    ],
)
def test_a_word_near_no_known_one_is_left_alone(typed: str) -> None:
    assert Speller(VOCABULARY).correct(words(typed), ROOM) == words(typed)


def test_a_place_of_another_environment_is_not_a_known_word_here() -> None:
    grid = place_words(["table", "chair", "charger", "fridge"])
    assert Speller(VOCABULARY).correct(["windw"], grid) == ["windw"]
    assert Speller(VOCABULARY).correct(["windw"], ROOM) == ["window"]
    assert Speller([*VOCABULARY, "over"]).correct(["oven"], grid) == ["oven"]


def test_chat_shorthand_is_written_out_unless_a_place_is_named_so() -> None:
    typed = words("pls go to ur dock n the oven b4 noon, u know")
    assert Speller(VOCABULARY).correct(typed, ROOM) == words(
        "please go to your dock and the oven before noon, you know"
    )
    assert Speller(VOCABULARY).correct(words("go to n, not u"), ["n", "u"]) == words(
        "go to n, not u"
    )
