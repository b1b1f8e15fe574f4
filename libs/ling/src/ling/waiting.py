"""Polling until a deadline, written once: services starting, peers being routed, replies.

``poll(attempt, timeout)`` calls ``attempt(left)`` (``left``: the seconds still to go, for an
attempt that itself blocks, such as a query) until it returns something other than None, and
sleeps ``interval`` between attempts, never past the deadline; None when time runs out. An
attempt that raises ends the wait with its exception (a process that died while starting).
``wait_until(condition, timeout)`` is the same for a yes/no question.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")


def poll(attempt: Callable[[float], T | None], timeout: float, interval: float = 0.1) -> T | None:
    """The first result of ``attempt`` that is not None, or None after ``timeout`` s; the
    attempt runs at least once."""
    deadline = time.monotonic() + timeout
    while True:
        result = attempt(max(0.0, deadline - time.monotonic()))
        if result is not None:
            return result
        left = deadline - time.monotonic()
        if left <= 0:
            return None
        time.sleep(min(interval, left))


def wait_until(condition: Callable[[], bool], timeout: float, interval: float = 0.1) -> bool:
    """Whether ``condition()`` became true within ``timeout`` s (asked at least once)."""
    return poll(lambda _: True if condition() else None, timeout, interval) is not None
