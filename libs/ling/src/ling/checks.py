"""A service's health: named checks, run on a thread of their own, that say whether it serves.

``ling.service.run`` checks the bus session and the gRPC worker pool itself; a service adds
what it depends on (its store) with ``Parts.check``. Every ``interval`` seconds each check runs
on a daemon thread of its own and may take ``timeout`` seconds: it fails by raising or by not
answering in time (a store that hangs is as broken as one that refuses), and a check that still
hangs is not started again. While any check fails the service is down: ``on_change(False)``,
and the runner says NOT_SERVING and withdraws its liveliness token, so that orchestrators
restart it or route around it; ``on_change(True)`` once every check passes again. A check that
starts failing logs one WARNING saying what broke; one that passes again one INFO.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

from ling.settings import redacted

log = logging.getLogger(__name__)

#: Raises (anything) when what it checks is broken; its return value is ignored.
Check = Callable[[], object]


class _Run:
    """One run of a check, on a daemon thread: a check that hangs never holds up the exit."""

    def __init__(self, name: str, check: Check) -> None:
        self.started = time.monotonic()
        self.done = threading.Event()
        self.error: str | None = None
        self._check = check
        threading.Thread(target=self._run, name=f"check-{name}", daemon=True).start()

    def _run(self) -> None:
        try:
            self._check()
        except Exception as exc:  # any failure is the check's answer
            self.error = " ".join(redacted(f"{type(exc).__name__}: {exc}").split())
        finally:
            self.done.set()


class Checks:
    """Named checks, run every ``interval`` s once started."""

    def __init__(self, interval: float, timeout: float) -> None:
        self.interval, self.timeout = interval, timeout
        self._on_change: Callable[[bool], object] = lambda up: None
        self._checks: dict[str, Check] = {}
        self._runs: dict[str, _Run] = {}
        self._failing: dict[str, str] = {}
        self._up = True
        self._lock = threading.Lock()  # one judgement at a time; none after stop
        self._stopped = threading.Event()

    def add(self, name: str, check: Check) -> None:
        if name in self._checks:
            raise ValueError(f"a health check named {name!r} exists already")
        self._checks[name] = check

    def start(self, on_change: Callable[[bool], object]) -> None:
        """Run the checks from now on; ``on_change`` hears the service go down and up."""
        self._on_change = on_change
        threading.Thread(target=self._loop, name="health-checks", daemon=True).start()

    def stop(self) -> None:
        """No ``on_change`` after this returns (the runner is saying NOT_SERVING for good)."""
        with self._lock:
            self._stopped.set()

    def run_once(self) -> dict[str, str]:
        """One round: every check, then up or down; the checks that failed, and why."""
        for name, check in self._checks.items():
            run = self._runs.get(name)
            if run is None or run.done.is_set():
                self._runs[name] = _Run(name, check)
        deadline = time.monotonic() + self.timeout
        failures: dict[str, str] = {}
        for name, run in self._runs.items():
            if not run.done.wait(max(0.0, deadline - time.monotonic())):
                waited = time.monotonic() - run.started
                failures[name] = f"no answer within {waited:.1f} s"
            elif run.error is not None:
                failures[name] = run.error
        self._judge(failures)
        return failures

    def _loop(self) -> None:
        while not self._stopped.wait(self.interval):
            try:
                self.run_once()
            except Exception:  # no thread for a check, say: the next round tries again
                log.exception("a round of health checks failed")

    def _judge(self, failures: dict[str, str]) -> None:
        with self._lock:
            if self._stopped.is_set():
                return
            for name in sorted(failures.keys() - self._failing.keys()):
                log.warning(
                    "health check %s failed: %s; NOT_SERVING until it passes",
                    name,
                    failures[name],
                )
            for name in sorted(self._failing.keys() - failures.keys()):
                still = ", ".join(sorted(failures))
                log.info(
                    "health check %s passes again; %s",
                    name,
                    f"still failing: {still}" if still else "SERVING",
                )
            self._failing = failures
            up = not failures
            if up == self._up:
                return
            try:
                self._on_change(up)
            except Exception as exc:  # the bus may be what broke: tried again next round
                log.warning("could not say the service is %s: %s", "up" if up else "down", exc)
            else:
                self._up = up
