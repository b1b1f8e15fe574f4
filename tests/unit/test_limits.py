"""The checks of ``ling.limits``: each names the field and says what is allowed, and quotes a
long input cut."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from ling.errors import InvalidArgument, quote, within
from ling.limits import (
    MAX_NAME,
    MAX_TEXT,
    check_count,
    check_id,
    check_name,
    check_range,
    check_text,
    check_texts,
)


def refused(check: Callable[..., object], *args: object) -> InvalidArgument:
    with pytest.raises(InvalidArgument) as caught:
        check(*args)
    return caught.value


def test_a_text_must_say_something_within_the_limit() -> None:
    assert check_text("command", "x" * MAX_TEXT) == "x" * MAX_TEXT
    assert refused(check_text, "command", " \n").description == "must not be empty"
    error = refused(check_text, "command", "x" * (MAX_TEXT + 1))
    assert (error.field, error.description) == (
        "command",
        "has 1,001 characters; at most 1,000 are allowed",
    )


def test_names_may_be_empty_only_when_not_required() -> None:
    assert check_name("fleet", "", required=False) == ""
    assert refused(lambda: check_name("trainer", "", required=True)).field == "trainer"
    assert "at most 200" in str(refused(lambda: check_name("robot", "r" * 201, required=False)))


@pytest.mark.parametrize("bad", ["", "a/b", "a*", "$x", "q?", "#1", "k" * (MAX_NAME + 1)])
def test_an_id_is_a_short_name_that_fits_in_a_zenoh_key(bad: str) -> None:
    assert refused(check_id, bad, "robot_id").field == "robot_id"


def test_an_id_quotes_a_long_input_cut() -> None:
    assert check_id("kuri-1") == "kuri-1"
    error = refused(check_id, "/" * 150)
    assert error.field == "id" and len(str(error)) < 160 and "150 characters" in str(error)
    assert quote("x" * 80) == repr("x" * 80)


def test_numbers_in_range_and_never_nan() -> None:
    assert check_range("k", 50, 1, 50) == 50
    assert refused(check_range, "k", 0, 1, 50).description == "must lie in [1, 50], not 0"
    assert refused(check_range, "step_seconds", float("nan"), 0.0, 60.0).field == "step_seconds"


def test_a_repeated_field_holds_at_most_its_limit() -> None:
    check_count("praise_examples", ["a"] * 10, 10)
    error = refused(check_count, "praise_examples", ["a"] * 11, 10)
    assert str(error) == "praise_examples: has 11 values; at most 10 are allowed"
    assert check_texts("blame_examples", ["no!", "wrong"], 10) == ("no!", "wrong")
    assert refused(check_texts, "blame_examples", ["no", ""], 10).field == "blame_examples[1]"
    assert refused(check_texts, "blame_examples", ["no"] * 11, 10).field == "blame_examples"


def test_within_names_the_field_inside_its_message() -> None:
    with pytest.raises(InvalidArgument) as caught, within("pairs[3]"):
        check_text("text", "")
    assert caught.value.field == "pairs[3].text"
    assert isinstance(caught.value, ValueError)  # what settings and the bus catch
