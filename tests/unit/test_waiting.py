"""``ling.waiting``: polling until a deadline."""

from __future__ import annotations

import time

import pytest

from ling.waiting import poll, wait_until


def test_poll_returns_the_first_result_and_stops_asking() -> None:
    answers = iter([None, None, "ready", "later"])
    asked: list[float] = []

    def attempt(left: float) -> str | None:
        asked.append(left)
        return next(answers)

    assert poll(attempt, 5.0, interval=0.0) == "ready"
    assert len(asked) == 3 and all(0 < left <= 5.0 for left in asked)
    assert asked == sorted(asked, reverse=True)  # the time left only shrinks


def test_poll_gives_up_at_the_deadline_and_sleeps_between_attempts() -> None:
    calls = 0

    def never(_: float) -> None:
        nonlocal calls
        calls += 1

    began = time.monotonic()
    assert poll(never, 0.3, interval=0.1) is None
    took = time.monotonic() - began
    assert 0.3 <= took < 1.0 and 3 <= calls <= 5


def test_falsy_results_other_than_none_count() -> None:
    assert poll(lambda _: 0, 1.0) == 0
    assert poll(lambda _: [], 1.0) == []


def test_an_attempt_that_raises_ends_the_wait() -> None:
    def broken(_: float) -> None:
        raise RuntimeError("the process died")

    with pytest.raises(RuntimeError, match="died"):
        poll(broken, 5.0)


def test_wait_until_asks_at_least_once_even_without_time() -> None:
    assert wait_until(lambda: True, 0.0)
    assert not wait_until(lambda: False, 0.0)
    ticks = iter(range(100))
    assert wait_until(lambda: next(ticks) >= 3, 5.0, interval=0.0)
