"""The served model: read by many requests at once, replaced atomically after learning.

``learn()`` queues taught pairs and returns at once; a background thread fine-tunes a copy
(``engine.learn``, with replay of the corpus), swaps it in, bumping the version, and hands it to
``on_learned`` (``Shelf.save`` writes it to disk). Requests always see one whole model: the swap
is a single reference assignment under a lock.
"""

from __future__ import annotations

import logging
import queue
import threading
from collections.abc import Callable

from ling.errors import ResourceExhausted, within
from ling.gltl.formula import Formula
from ling.limits import MAX_LEARN_PENDING
from translator import metrics
from translator.corpus import Pair, corpus
from translator.engine import Translator, learn

log = logging.getLogger(__name__)
Taught = tuple[str, Formula, list[str]]


class ServedModel:
    def __init__(
        self,
        translator: Translator,
        replay: Callable[[], list[Pair]] = corpus,
        on_learned: Callable[[Translator], object] = lambda _: None,
    ) -> None:
        self._translator = translator
        self._on_learned = on_learned
        self._lock = threading.Lock()
        self._queue: queue.Queue[list[Taught] | None] = queue.Queue()
        self._replay = replay
        self._busy = threading.Event()
        self._stopping = threading.Event()
        self._pending = 0
        self._worker = threading.Thread(
            target=self._learn_forever, name="translator-learn", daemon=True
        )
        self._worker.start()

    @property
    def current(self) -> Translator:
        with self._lock:
            return self._translator

    @property
    def version(self) -> int:
        return int(self.current.meta.get("version", 1))

    @property
    def learning(self) -> bool:
        return self._busy.is_set() or not self._queue.empty()

    @property
    def pending(self) -> int:
        """Pairs queued or being learned."""
        with self._lock:
            return self._pending

    def learn(self, taught: list[Taught]) -> tuple[int, int]:
        """Queue the pairs the served model has not learned; (version that will hold them,
        pairs waiting), the version serving now if it holds them all. A pair that cannot be
        learned is refused now (InvalidArgument naming ``pairs[i].formula``), not in the
        background after the caller was told it would be; ResourceExhausted when they would
        make more than MAX_LEARN_PENDING wait."""
        model = self.current
        for i, (text, formula, props) in enumerate(taught):
            with within(f"pairs[{i}]"):
                model.taught_pair(text, formula, props)
        taught = [pair for pair in taught if not model.knows(pair[0], pair[1])]
        with self._lock:
            if not taught:
                return int(self._translator.meta.get("version", 1)), self._pending
            if self._pending + len(taught) > MAX_LEARN_PENDING:
                raise ResourceExhausted(
                    f"{self._pending:,} pairs wait to be learned; {len(taught)} more would pass "
                    f"the {MAX_LEARN_PENDING:,} a translator holds (MAX_LEARN_PENDING): try "
                    "again when it has learned some"
                )
            self._pending += len(taught)
            pending = self._pending
            target = int(self._translator.meta.get("version", 1)) + self._queue.qsize() + 1
        self._queue.put(taught)
        return target, pending

    def stop(self) -> None:
        """Finish the job under way, drop the rest (what knowledge holds is replayed at the
        next start) and end the worker."""
        self._stopping.set()
        self._queue.put(None)
        self._worker.join(timeout=30)

    def _learn_forever(self) -> None:
        while (taught := self._queue.get()) is not None and not self._stopping.is_set():
            self._busy.set()
            try:
                updated = learn(self.current, taught, self._replay())
                with self._lock:
                    self._translator = updated
                    self._pending -= len(taught)
                metrics.LEARNING_JOBS.labels("done").inc()
                log.info(
                    "learned %d pair(s); serving version %s",
                    len(taught),
                    updated.meta.get("version"),
                )
            except Exception:
                metrics.LEARNING_JOBS.labels("failed").inc()
                log.exception(
                    "learning %d pair(s) failed; the served model is unchanged", len(taught)
                )
                with self._lock:
                    self._pending -= len(taught)
            else:
                self._keep(updated)
            finally:
                self._busy.clear()

    def _keep(self, updated: Translator) -> None:
        try:
            self._on_learned(updated)
        except Exception:  # it serves all the same, and the next version may be kept
            metrics.LEARNING_JOBS.labels("unsaved").inc()
            log.exception("version %s is served but could not be saved", updated.meta["version"])
