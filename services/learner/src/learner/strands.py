"""Sessions' work on a bounded pool of threads: each session a strand, its turns in order.

A learner drives thousands of sessions, and each one mostly waits (out its step's pause, or
for its trainer), so a thread each would be thousands of idle threads. A ``Strand`` runs the
turns of one session one at a time, never two at once, on the threads of a ``Pool`` (at most
``workers`` at once, LING_LEARNER_WORKERS). Between turns it holds no thread: a turn returns
when it wants the next (the end of a pause), and the pool's timer wakes it then, or ``wake``
does sooner (a trainer's request, the robot coming or going). A turn that waits for a robot's
answer holds its thread for that wait.
"""

from __future__ import annotations

import heapq
import itertools
import logging
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

log = logging.getLogger(__name__)
Turn = Callable[[], float | None]  # returns when the next turn is due (monotonic); None: on wake


class Pool:
    """The threads that run strands' turns, and the timer that wakes strands when due."""

    def __init__(self, workers: int, name: str = "sessions") -> None:
        self._executor = ThreadPoolExecutor(workers, thread_name_prefix=name)
        self._timers: list[tuple[float, int, Strand]] = []
        self._order = itertools.count()  # breaks ties between timers of one instant
        self._changed = threading.Condition()
        self._stopped = False
        self._live = 0  # strands not ended
        self._timer = threading.Thread(target=self._fire, name=f"{name}-timer", daemon=True)
        self._timer.start()

    def strand(self, turn: Turn) -> Strand:
        with self._changed:
            self._live += 1
        return Strand(self, turn)

    def live(self) -> int:
        """How many strands have not ended."""
        with self._changed:
            return self._live

    def stop(self) -> None:
        """No more timers, nor turns not begun (a turn waiting for a robot is not waited for)."""
        with self._changed:
            self._stopped = True
            self._changed.notify()
        self._timer.join(timeout=10)
        self._executor.shutdown(wait=False, cancel_futures=True)

    def _submit(self, strand: Strand) -> None:
        try:
            self._executor.submit(strand.take_turn)
        except RuntimeError:  # stopped: a late wake (the robot came back as the learner stops)
            log.debug("a wake after the pool stopped is dropped")

    def _ended(self) -> None:
        with self._changed:
            self._live -= 1

    def _at(self, due: float, strand: Strand) -> None:
        with self._changed:
            heapq.heappush(self._timers, (due, next(self._order), strand))
            if self._timers[0][2] is strand:  # sooner than the timer waits for
                self._changed.notify()

    def _fire(self) -> None:
        while True:
            with self._changed:
                while not self._stopped and (
                    not self._timers or self._timers[0][0] > time.monotonic()
                ):
                    wait = self._timers[0][0] - time.monotonic() if self._timers else None
                    self._changed.wait(wait)
                if self._stopped:
                    return
                due, _, strand = heapq.heappop(self._timers)
            strand.wake_if_due(due)


class Strand:
    """The turns of one session: one at a time, in order, on the pool's threads."""

    def __init__(self, pool: Pool, turn: Turn) -> None:
        self._pool = pool
        self._turn = turn
        self._lock = threading.Lock()
        self._queued = False  # a turn is submitted and has not begun
        self._running = False
        self._again = False  # woken while its turn ran: one more turn right after
        self._due: float | None = None  # its timer's instant, when it waits for one
        self._ending = False
        self.ended = threading.Event()  # set once its last turn has returned

    def wake(self) -> None:
        """A turn soon: now if no turn runs, else right after the one that runs."""
        with self._lock:
            if self.ended.is_set():
                return
            if self._running:
                self._again = True
                return
            if self._queued:
                return
            self._queued, self._due = True, None
        self._pool._submit(self)

    def wake_if_due(self, due: float) -> None:
        """The timer's call: a turn if it still waits for the instant ``due``."""
        with self._lock:
            current = self._due == due
        if current:
            self.wake()

    def end(self) -> None:
        """Called by a turn: it is the last."""
        self._ending = True

    def take_turn(self) -> None:
        with self._lock:
            self._queued, self._running = False, True
        try:
            due = self._turn()
        except Exception:  # a turn guards its own work: this is a bug, and the strand goes on
            log.exception("a session's turn failed")
            due = time.monotonic() + 1.0
        with self._lock:
            self._running = False
            if self._ending:
                self.ended.set()
                again = False
            else:
                again, self._again = self._again, False
                self._due = None if again else due
        if self.ended.is_set():
            self._pool._ended()
        elif again:
            self.wake()
        elif due is not None:
            self._pool._at(due, self)
