"""A store that cannot be reached is UNAVAILABLE, said once for every service's store.

``reachable(what)`` decorates a store's methods: Redis's connection errors and timeouts, and
SQLite's operational errors of a file it cannot use now (locked, busy, unreadable, full),
become ``ling.errors.Unavailable`` saying which store, so that a caller gets UNAVAILABLE (retry
later) rather than an internal error with a traceback per call. Redis clients are made with
``RedisTarget.options``, whose timeouts (``ling.limits.REDIS_TIMEOUT_S``) make a Redis that
vanished an error, not a hang, by ``redis_client``: a cluster's client when the target is a
node of a Redis Cluster, which routes each command to the master of its keys' slot (every
store keeps its keys under one hash tag, so that its transactions and scripts stay in one
slot).
"""

from __future__ import annotations

import functools
import sqlite3
from collections.abc import Callable
from typing import ParamSpec, TypeVar, cast

import redis
from redis.cluster import RedisCluster

from ling.errors import Unavailable
from ling.settings import RedisTarget

P = ParamSpec("P")
R = TypeVar("R")

#: What Redis raises when it cannot be reached, rather than for a bad command: a cluster's
#: errors while a replica takes over from a master included.
UNREACHABLE = (
    redis.ConnectionError,
    redis.TimeoutError,
    redis.exceptions.ClusterDownError,
    redis.exceptions.TryAgainError,
    redis.exceptions.SlotNotCoveredError,
)
#: What SQLite's OperationalError says when the file cannot be used now (and not for a bug of
#: ours, "no such table" say, which is OperationalError too).
SQLITE_UNREACHABLE = ("locked", "busy", "disk i/o", "unable to open", "readonly", "full")


def tagged(prefix: str, *parts: str) -> str:
    """A store's key: its ``parts`` under the hash tag ``{prefix}``, so that every key of one
    store lies in one cluster slot."""
    return ":".join((f"{{{prefix}}}", *parts))


def glob_escaped(text: str) -> str:
    """``text`` matched literally in a SCAN pattern."""
    return "".join(f"\\{c}" if c in "*?[]\\" else c for c in text)


def delete_tagged(target: RedisTarget, prefix: str) -> int:
    """Delete every key under the hash tag ``{prefix}`` (on every master of a cluster): a
    store's whole state, as tests and benchmarks leave a shared Redis; how many."""
    client = redis_client(target)
    try:
        keys = list(client.scan_iter(match=glob_escaped(tagged(prefix, "")) + "*", count=10_000))
        for start in range(0, len(keys), 10_000):  # one slot: a cluster deletes them together
            client.delete(*keys[start : start + 10_000])
        return len(keys)
    finally:
        client.close()


def redis_client(target: RedisTarget, decode_responses: bool = False) -> redis.Redis:
    """A client of ``target`` (``RedisTarget.options``): of the cluster it is a node of, when
    it is one, typed as the commands the two clients share."""
    options = {"decode_responses": decode_responses, **target.options()}
    if target.cluster:
        return cast(redis.Redis, RedisCluster.from_url(target.url, **options))  # type: ignore[no-untyped-call]
    return redis.Redis.from_url(target.url, **options)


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
