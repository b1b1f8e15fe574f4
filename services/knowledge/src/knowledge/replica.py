"""One process's view of the knowledge: the store as the truth, an index following its feed.

At start the index is loaded from the store; a thread then follows the change feed from the
revision read before loading (changes seen twice converge: every change carries the whole
entry), applies each change to the index in feed order and hands it to the watchers. So every
replica on one backend sees every replica's writes, in the same order. A write waits until the
follower has applied it, so the writer's next lookup sees it; the writer alone publishes it.
"""

from __future__ import annotations

import logging
import queue
import threading
from collections.abc import Callable, Iterator
from dataclasses import replace

from knowledge import metrics
from knowledge.entries import (
    Change,
    ChangeKind,
    Draft,
    Entry,
    Lagged,
    Query,
    Scope,
    revision_order,
)
from knowledge.index import KnowledgeIndex, Match
from knowledge.store import Store, now_us
from ling.errors import NotFound, Unavailable, quote

log = logging.getLogger(__name__)
#: How long one read of the feed waits; bounds how long stopping takes.
FOLLOW_S = 0.25
#: How long a write waits for the follower before it answers anyway.
APPLY_TIMEOUT_S = 5.0
#: Changes a watcher may have pending before it is dropped (``Lagged``).
WATCH_BACKLOG = 10_000


class Subscription:
    """The changes of one fleet (all if ''), from when it was made until it is closed."""

    def __init__(self, fleet: str) -> None:
        self.fleet = fleet
        self._queue: queue.SimpleQueue[Change | None] = queue.SimpleQueue()
        self._closed = False
        self._lagged = False

    def offer(self, change: Change) -> None:
        if self._closed or (self.fleet and change.entry.fleet != self.fleet):
            return
        if self._queue.qsize() >= WATCH_BACKLOG:
            self._lagged = True
            self.close()
            return
        self._queue.put(change)

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._queue.put(None)

    def __iter__(self) -> Iterator[Change]:
        """Blocks for each change; ends when closed, raising ``Lagged`` if it fell behind."""
        while (change := self._queue.get()) is not None:
            yield change
        if self._lagged:
            raise Lagged(f"watcher dropped: more than {WATCH_BACKLOG:,} changes pending")


class Replica:
    def __init__(self, store: Store, publish: Callable[[Change], None] = lambda _: None) -> None:
        self.store = store
        self._publish = publish
        self._applied = store.head()
        self.index = KnowledgeIndex(store.entries())
        self._progress = threading.Condition()
        self._subscriptions: set[Subscription] = set()
        self._closing = False
        self._stop = threading.Event()
        self._follower = threading.Thread(target=self._follow, name="knowledge-feed", daemon=True)
        self._follower.start()

    # --- the domain's operations ---------------------------------------------------------------

    def put(self, draft: Draft) -> tuple[Entry, bool]:
        change, created = self.store.put(draft)
        self._written(change)
        return change.entry, created

    def share(self, entry_id: str, trainer: str) -> Entry:
        return self._changed(*self.store.set_scope(entry_id, trainer, Scope.FLEET))

    def revoke(self, entry_id: str, trainer: str) -> Entry:
        return self._changed(*self.store.set_scope(entry_id, trainer, Scope.PRIVATE))

    def confirm(self, entry_id: str, trainer: str, fleet: str) -> Entry:
        return self._changed(*self.store.confirm(entry_id, trainer, fleet))

    def delete(self, entry_id: str, trainer: str) -> Entry:
        change = self.store.delete(entry_id, trainer)
        self._written(change)
        return change.entry

    def get(self, entry_id: str) -> Entry:
        """The entry as stored; NotFound when there is none."""
        entry = self.store.get(entry_id)
        if entry is None:
            raise NotFound(f"no entry {quote(entry_id)}")
        return entry

    def lookup(self, query: Query) -> list[Match]:
        """The index's matches, each counted as used (the counts returned are the store's)."""
        matches = self.index.lookup(query)
        metrics.LOOKUPS.labels("hit" if matches else "miss").inc()
        counts = self.store.mark_used([m.entry.id for m in matches])
        return [
            Match(replace(m.entry, used_count=counts[m.entry.id]), m.score)
            for m in matches
            if m.entry.id in counts
        ]

    def trusted(self, after: str, limit: int, confirmations: int) -> list[Entry]:
        """Every fleet's shared entries confirmed ``confirmations`` times, a page by id from
        the index (``KnowledgeIndex.trusted``)."""
        return self.index.trusted(after, limit, confirmations)

    def subscribe(self, fleet: str) -> Subscription:
        subscription = Subscription(fleet)
        with self._progress:
            if self._closing:
                subscription.close()
            else:
                self._subscriptions.add(subscription)
        return subscription

    def unsubscribe(self, subscription: Subscription) -> None:
        subscription.close()
        with self._progress:
            self._subscriptions.discard(subscription)

    # --- lifecycle ------------------------------------------------------------------------------

    def end_watches(self) -> None:
        """Close every subscription, and every later one at once (the server is stopping)."""
        with self._progress:
            self._closing = True
            subscriptions, self._subscriptions = self._subscriptions, set()
        for subscription in subscriptions:
            subscription.close()

    def close(self) -> None:
        """Stop following the feed (the store stays open: its owner closes it)."""
        self.end_watches()
        self._stop.set()
        self._follower.join()

    # --- internals ------------------------------------------------------------------------------

    def _changed(self, entry: Entry, change: Change | None) -> Entry:
        """The entry after a write that may have changed nothing (then nothing is published)."""
        if change is not None:
            self._written(change)
        return entry

    def _written(self, change: Change) -> None:
        """Publish a change this replica wrote, and wait until its index holds it."""
        try:
            self._publish(change)
        except Exception:  # the store has it: a lost publication must not fail the write
            log.exception("could not publish change %s", change.revision)
        target = revision_order(change.revision)
        with self._progress:
            if not self._progress.wait_for(
                lambda: revision_order(self._applied) >= target, APPLY_TIMEOUT_S
            ):
                log.warning("change %s not applied within %s s", change.revision, APPLY_TIMEOUT_S)

    def _follow(self) -> None:
        while not self._stop.is_set():
            try:
                changes = self.store.changes(self._applied, FOLLOW_S)
            except Unavailable as exc:  # an outage: keep trying, the feed resumes where it was
                log.warning("the change feed is out of reach, trying again: %s", exc)
                self._stop.wait(1.0)
                continue
            except Exception:  # anything else is a bug: its traceback, and keep trying
                log.exception("reading the change feed after %s", self._applied)
                self._stop.wait(1.0)
                continue
            if not changes:
                continue
            for change in changes:
                self.index.apply(change)
            applied = now_us()
            for change in changes:
                if change.kind is not ChangeKind.DELETE:
                    metrics.FEED_LAG.observe(max(applied - change.entry.updated, 0) / 1e6)
            with self._progress:
                self._applied = changes[-1].revision
                self._progress.notify_all()
                subscriptions = list(self._subscriptions)
            for subscription in subscriptions:
                for change in changes:
                    subscription.offer(change)
