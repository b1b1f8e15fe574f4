"""A store that cannot be reached is UNAVAILABLE, said once for every service's store.

``reachable(what)`` decorates a store's methods: Redis's connection errors and timeouts, and
SQLite's operational errors of a file it cannot use now (locked, busy, unreadable, full),
become ``ling.errors.Unavailable`` saying which store, so that a caller gets UNAVAILABLE (retry
later) rather than an internal error with a traceback per call. Redis clients are made with
``RedisTarget.options``, whose timeouts (``ling.limits.REDIS_TIMEOUT_S``) make a Redis that
vanished an error, not a hang.
"""

from __future__ import annotations

import functools
import sqlite3
from collections.abc import Callable
from typing import ParamSpec, TypeVar

import redis

from ling.errors import Unavailable

P = ParamSpec("P")
R = TypeVar("R")

#: What Redis raises when it cannot be reached, rather than for a bad command.
UNREACHABLE = (redis.ConnectionError, redis.TimeoutError)
#: What SQLite's OperationalError says when the file cannot be used now (and not for a bug of
#: ours, "no such table" say, which is OperationalError too).
SQLITE_UNREACHABLE = ("locked", "busy", "disk i/o", "unable to open", "readonly", "full")


def reachable(what: str) -> Callable[[Callable[P, R]], Callable[P, R]]:
    """A decorator: ``UNREACHABLE`` errors of the method as Unavailable naming ``what``."""

    def decorate(method: Callable[P, R]) -> Callable[P, R]:
        @functools.wraps(method)
        def call(*args: P.args, **kwargs: P.kwargs) -> R:
            try:
                return method(*args, **kwargs)
            except UNREACHABLE as exc:
                raise Unavailable(f"{what} cannot be reached: {exc}") from None
            except sqlite3.OperationalError as exc:
                if not any(words in str(exc).lower() for words in SQLITE_UNREACHABLE):
                    raise
                raise Unavailable(f"{what} cannot be used now: {exc}") from None

        return call

    return decorate
