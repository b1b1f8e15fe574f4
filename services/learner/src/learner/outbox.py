"""Learned pairs on their way to knowledge: none is lost when knowledge is down at Finish.

A session that finishes hands what it learned to ``Outbox.send``. A pair knowledge does not take
now (UNAVAILABLE: down, restarting, out of reach) is kept in the learner's store as an active
"outbox" record, and a thread of the outbox puts it again every ``RETRY_SECONDS`` until
knowledge takes it; a learner restarted meanwhile finds it in its store and goes on. A pair
knowledge refuses (a bad pair, a trainer over their quota) is not tried again: trying cannot
change the answer, and the log says why. A put whose answer was lost and that is tried again
counts the pair taught once more, as teaching it again would.
"""

from __future__ import annotations

import json
import logging
import threading
from dataclasses import asdict, dataclass

from learner.peers import KnowledgeClient, PeerRejected, PeerUnavailable
from learner.store import Store
from ling.errors import DomainError
from ling.gltl.parser import parse

log = logging.getLogger(__name__)
KIND = "outbox"
RETRY_SECONDS = 5.0


@dataclass(frozen=True)
class Pair:
    """A learned pair as knowledge's Put takes it; the formula in infix text."""

    command: str
    formula: str
    environment: str
    trainer: str
    robot: str
    fleet: str
    share: bool


class Outbox:
    """Sends pairs to ``knowledge`` through ``store``; ``start`` retries what waits there."""

    def __init__(self, store: Store, knowledge: KnowledgeClient) -> None:
        self.store, self.knowledge = store, knowledge
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._retry_forever, name="outbox", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=10)

    def send(self, key: str, pair: Pair) -> bool:
        """Put ``pair`` now; if knowledge cannot take it now, keep it under ``key`` (one per
        learned pair: a Finish tried again keeps it once) to be put later. Whether knowledge
        holds it now. PeerRejected when knowledge refuses it."""
        try:
            self._put(pair)
        except PeerUnavailable as exc:
            self.store.put(KIND, key, json.dumps({"key": key, **asdict(pair)}).encode(), True)
            log.warning("the learned pair %r is kept to be stored later: %s", pair.command, exc)
            return False
        return True

    def waiting(self) -> int:
        """Pairs waiting for knowledge."""
        return len(self.store.active(KIND))

    def retry(self) -> None:
        """One round: put every waiting pair; those knowledge takes or refuses leave the box."""
        for raw in self.store.active(KIND):
            record = json.loads(raw)
            key = record.pop("key")
            try:
                pair = Pair(**record)
                self._put(pair)
            except PeerUnavailable:
                return  # knowledge is still away: the next round
            except PeerRejected as exc:
                log.error("the learned pair %r was refused, not stored: %s", pair.command, exc)
            except Exception:  # a record this learner cannot read: never blocks the others
                log.exception("the outbox record %s cannot be sent; it is dropped", key)
            else:
                log.info("the learned pair %r is stored now", pair.command)
            self.store.put(KIND, key, raw, active=False)

    def _put(self, pair: Pair) -> None:
        """Knowledge's Put; a refusal that asking again cannot change is PeerRejected."""
        try:
            self.knowledge.put(
                pair.command,
                parse(pair.formula),
                pair.environment,
                pair.trainer,
                pair.robot,
                pair.fleet,
                pair.share,
            )
        except PeerUnavailable as exc:
            if exc.retryable:
                raise
            raise PeerRejected(str(exc)) from None

    def _retry_forever(self) -> None:
        while not self._stop.wait(RETRY_SECONDS):
            try:
                self.retry()
            except DomainError as exc:  # the learner's own store out of reach: next round
                log.warning("the outbox could not be read: %s", exc)
            except Exception:  # never the thread: the next round tries again
                log.exception("a round of the outbox failed")
