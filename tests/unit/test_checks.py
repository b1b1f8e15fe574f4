"""Health checks (``ling.checks``): down while one fails or hangs, up once all pass; one WARNING
when a check starts failing, one INFO when it passes again; nothing said after stop. And the
runner's check of its gRPC workers: busy is not broken."""

from __future__ import annotations

import logging
import re
import threading
import time

import pytest

from ling.checks import Checks
from ling.service import _Workers
from ling.waiting import wait_until


class Switch:
    """A check that fails while ``broken`` says why."""

    def __init__(self) -> None:
        self.broken: str | None = None

    def __call__(self) -> None:
        if self.broken is not None:
            raise ConnectionError(self.broken)


def records(caplog: pytest.LogCaptureFixture) -> list[tuple[str, str]]:
    return [(r.levelname, r.getMessage()) for r in caplog.records if r.name == "ling.checks"]


def test_a_failing_check_takes_the_service_down_once_and_up_again_once(
    caplog: pytest.LogCaptureFixture,
) -> None:
    store, bus = Switch(), Switch()
    checks = Checks(interval=3600, timeout=5)
    checks.add("store", store)
    checks.add("bus", bus)
    said: list[bool] = []
    checks.start(said.append)
    caplog.set_level(logging.INFO, "ling.checks")
    try:
        assert checks.run_once() == {} and said == []
        store.broken = "Error 111 connecting to 127.0.0.1:6380. Connection refused."
        assert checks.run_once() == {"store": f"ConnectionError: {store.broken}"}
        assert checks.run_once() == {"store": f"ConnectionError: {store.broken}"}
        bus.broken = "closed"
        checks.run_once()
        store.broken = None
        assert checks.run_once() == {"bus": "ConnectionError: closed"}
        bus.broken = None
        assert checks.run_once() == {}
    finally:
        checks.stop()
    assert said == [False, True]
    assert records(caplog) == [
        (
            "WARNING",
            "health check store failed: ConnectionError: Error 111 connecting to "
            "127.0.0.1:6380. Connection refused.; NOT_SERVING until it passes",
        ),
        (
            "WARNING",
            "health check bus failed: ConnectionError: closed; NOT_SERVING until it passes",
        ),
        ("INFO", "health check store passes again; still failing: bus"),
        ("INFO", "health check bus passes again; SERVING"),
    ]


def test_a_check_that_hangs_fails_and_is_not_started_again_while_it_hangs() -> None:
    release = threading.Event()
    runs: list[int] = []

    def hangs() -> None:
        runs.append(1)
        release.wait()

    checks = Checks(interval=3600, timeout=0.2)
    checks.add("store", hangs)
    said: list[bool] = []
    checks.start(said.append)
    try:
        assert re.fullmatch(r"no answer within [\d.]+ s", checks.run_once()["store"])
        assert re.fullmatch(r"no answer within [\d.]+ s", checks.run_once()["store"])  # the first
        assert len(runs) == 1 and said == [False]
        release.set()
        assert wait_until(lambda: checks.run_once() == {}, 5)
        assert said == [False, True]
    finally:
        checks.stop()
        release.set()


def test_the_checks_run_on_their_own_thread_and_say_nothing_after_stop() -> None:
    store = Switch()
    store.broken = "gone"
    checks = Checks(interval=0.05, timeout=1)
    checks.add("store", store)
    said: list[bool] = []
    checks.start(said.append)
    assert wait_until(lambda: said == [False], 5)
    checks.stop()
    store.broken = None
    checks.run_once()
    assert said == [False]


def test_a_password_in_a_failure_is_not_logged() -> None:
    def refuses() -> None:
        raise ConnectionError("cannot reach redis://knowledge:s3cret@redis:6379/0")

    checks = Checks(interval=3600, timeout=1)
    checks.add("store", refuses)
    assert checks.run_once() == {
        "store": "ConnectionError: cannot reach redis://knowledge:***@redis:6379/0"
    }


def test_two_checks_cannot_share_a_name() -> None:
    checks = Checks(interval=1, timeout=1)
    checks.add("store", lambda: None)
    with pytest.raises(ValueError, match="store"):
        checks.add("store", lambda: None)


def test_busy_workers_that_finish_calls_pass_and_stuck_ones_fail() -> None:
    """The gRPC workers' check: all busy is healthy while calls finish, not when none does."""
    workers = _Workers(1, thread_name_prefix="test")
    try:
        for _ in range(8):  # a queue of short calls: the probe waits behind them
            workers.submit(time.sleep, 0.1)
        workers.check(0.3)
        workers.check(5.0)  # the queue drained
        stuck = threading.Event()
        workers.submit(stuck.wait, 10)
        with pytest.raises(RuntimeError, match="none finished one"):
            workers.check(0.3)
        stuck.set()
        workers.check(2.0)
    finally:
        workers.shutdown(wait=True)
