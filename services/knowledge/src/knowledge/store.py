"""The store interface: the source of truth, with its change feed, behind one class.

What a put, a scope change, a confirmation or a delete does to an entry is decided here, once,
for every backend; a backend only provides the atomic read-decide-write-append (``_write``) and
reads. Every write appends a ``Change`` to the feed; its revision increases
(``revision_order``). The feed keeps about the last ``FEED_LENGTH`` changes: a replica further
behind must restart. A write that makes a new entry (a put) counts its trainer's entries in the
same transaction and is refused beyond the store's ``quota`` (``admitted``); a put counted on an
existing entry takes none.
"""

from __future__ import annotations

import abc
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import fields, replace

from knowledge.entries import (
    Change,
    ChangeKind,
    Confirmation,
    Draft,
    Entry,
    Scope,
    entry_id,
    legacy_id,
    owns,
)
from ling.errors import FailedPrecondition, NotFound, PermissionDenied, ResourceExhausted, quote
from ling.limits import DEFAULT_PAGE, MAX_CONFIRMATIONS, MAX_PAGE, MAX_TRAINER_ENTRIES

FEED_LENGTH = 1_000_000

#: Given the entry as stored (None if absent), what to write, or None to write nothing.
Decision = Callable[[Entry | None], tuple[ChangeKind, Entry] | None]


class QuotaExceeded(ResourceExhausted):
    """A trainer holds as many entries as one may: a new one is refused until one is deleted."""


def admitted(entry: Entry, held: int, quota: int) -> None:
    """QuotaExceeded unless the trainer of ``entry``, a new one, holds fewer than ``quota``."""
    if held >= quota:
        raise QuotaExceeded(
            f"trainer {quote(entry.trainer)} of fleet {quote(entry.fleet)} holds {held:,} "
            f"entries, the quota of one trainer (LING_KNOWLEDGE_TRAINER_ENTRIES = {quota:,}): "
            "delete one first"
        )


def now_us() -> int:
    return time.time_ns() // 1_000


def taught(existing: Entry | None, draft: Draft, now: int) -> Entry:
    """The entry after a put: new, or counted once more.

    ``created`` and the first robot stay (the trainer and fleet, who own it, are the same); a
    put shared with the fleet is the trainer's consent and shares the entry, a private put never
    revokes (that takes ``Revoke``).
    """
    if existing is None:
        teaching = {f.name: getattr(draft, f.name) for f in fields(Draft)}
        return Entry(
            **teaching,
            id=entry_id(draft),
            taught_count=1,
            used_count=0,
            created=now,
            updated=now,
        )
    return replace(
        existing,
        robot=existing.robot or draft.robot,
        scope=Scope.FLEET if draft.scope is Scope.FLEET else existing.scope,
        taught_count=existing.taught_count + 1,
        updated=max(now, existing.updated),
    )


def owned(existing: Entry | None, entry_id: str, trainer: str) -> Entry:
    """The entry if ``trainer`` taught it; only they may share, revoke or delete it. By name:
    those requests name no fleet, and the servicer lets a trainer act only on an entry of their
    own fleet (the learner acts for any trainer it names)."""
    if existing is None:
        raise NotFound(f"no entry {quote(entry_id)}")
    if existing.trainer != trainer:
        raise PermissionDenied(f"entry {quote(entry_id)} belongs to another trainer")
    return existing


def rescoped(existing: Entry | None, entry_id: str, trainer: str, scope: Scope) -> Entry | None:
    """The entry with its new scope, or None when it has that scope already."""
    entry = owned(existing, entry_id, trainer)
    if entry.scope is scope:
        return None
    if scope is Scope.FLEET and not entry.fleet:
        raise FailedPrecondition(f"entry {entry_id} has no fleet to share with")
    return replace(entry, scope=scope, updated=max(now_us(), entry.updated))


def confirmed(
    existing: Entry | None, entry_id: str, trainer: str, fleet: str, now: int
) -> Entry | None:
    """The entry with ``trainer``'s confirmation, or None when they confirmed it already.

    Only a shared entry, by a trainer of its fleet other than the one who taught it.
    """
    if existing is None:
        raise NotFound(f"no entry {quote(entry_id)}")
    if owns(existing, trainer, fleet):
        raise FailedPrecondition(
            f"entry {entry_id} is {trainer}'s own: another trainer of the fleet confirms it"
        )
    if existing.scope is not Scope.FLEET:
        raise FailedPrecondition(f"entry {entry_id} is private: only shared entries are confirmed")
    if existing.fleet != fleet:
        raise PermissionDenied(
            f"entry {entry_id} is shared with fleet {quote(existing.fleet)}, not {quote(fleet)}"
        )
    if existing.confirmed_by(trainer):
        return None
    if len(existing.confirmations) >= MAX_CONFIRMATIONS:
        raise FailedPrecondition(
            f"entry {entry_id} has {MAX_CONFIRMATIONS} confirmations, as many as it can keep"
        )
    return replace(
        existing,
        confirmations=(*existing.confirmations, Confirmation(trainer, now)),
        updated=max(now, existing.updated),
    )


def _owns(existing: Entry | None, draft: Draft) -> bool:
    """Whether ``existing`` is an entry of the draft's trainer of its fleet."""
    return existing is not None and owns(existing, draft.trainer, draft.fleet)


def page(fetch: Callable[[int], list[Entry]], page_size: int) -> tuple[list[Entry], str]:
    """A page of what ``fetch(limit)`` reads in id order, and the last id of the page ('' after
    the last page); page_size 0 means DEFAULT_PAGE, at most MAX_PAGE."""
    size = min(page_size or DEFAULT_PAGE, MAX_PAGE)
    entries = fetch(size + 1)
    if len(entries) > size:
        return entries[:size], entries[size - 1].id
    return entries, ""


class Store(abc.ABC):
    """Entries and their change feed. Thread-safe; several processes may share one backend."""

    def __init__(self, quota: int = MAX_TRAINER_ENTRIES) -> None:
        #: Entries one trainer of a fleet may hold.
        self.quota = quota

    def put(self, draft: Draft) -> tuple[Change, bool]:
        """Store or count a teaching; True when the entry is new (QuotaExceeded when the
        trainer holds ``quota`` entries already).

        An entry of the same trainer of the same fleet under the teaching's ``legacy_id`` (put
        before the fleet was part of the id) is counted there; one of the same name in another
        fleet is someone else's, and the teaching gets an entry of its own.
        """

        def count(old: Entry | None) -> tuple[ChangeKind, Entry]:
            return ChangeKind.PUT, taught(old, draft, now_us())

        old_id = legacy_id(draft)
        if _owns(self.get(old_id), draft):  # counted there, unless deleted meanwhile
            _, change = self._write(old_id, lambda old: count(old) if _owns(old, draft) else None)
            if change is not None:
                return change, False
        before, change = self._write(entry_id(draft), count)
        assert change is not None  # a put always writes
        return change, before is None

    def set_scope(self, entry_id: str, trainer: str, scope: Scope) -> tuple[Entry, Change | None]:
        """Share or revoke; no change (None) when the entry has that scope already."""
        return self._update(
            entry_id, ChangeKind.SCOPE, lambda old: rescoped(old, entry_id, trainer, scope)
        )

    def confirm(self, entry_id: str, trainer: str, fleet: str) -> tuple[Entry, Change | None]:
        """Record ``trainer``'s confirmation; no change (None) when they had confirmed it."""
        return self._update(
            entry_id,
            ChangeKind.CONFIRM,
            lambda old: confirmed(old, entry_id, trainer, fleet, now_us()),
        )

    def delete(self, entry_id: str, trainer: str) -> Change:
        """Delete; the change carries the entry as it was."""
        _, change = self._write(
            entry_id, lambda old: (ChangeKind.DELETE, owned(old, entry_id, trainer))
        )
        assert change is not None
        return change

    def list_entries(
        self, trainer: str, fleet: str, page_size: int, page_token: str
    ) -> tuple[list[Entry], str]:
        """A page of the entries ``trainer`` may see, by id, and the next page's token.

        The token is the last id of the page, '' after the last page; page_size 0 means
        DEFAULT_PAGE, at most MAX_PAGE.
        """
        return page(lambda limit: self._visible(trainer, fleet, page_token, limit), page_size)

    def _update(
        self, entry_id: str, kind: ChangeKind, change: Callable[[Entry | None], Entry | None]
    ) -> tuple[Entry, Change | None]:
        """Write ``change``'s entry as a ``kind`` change; the entry as it is now, and the change
        (None when ``change`` left it as it was; it raises for a missing entry)."""

        def decide(old: Entry | None) -> tuple[ChangeKind, Entry] | None:
            new = change(old)
            return None if new is None else (kind, new)

        before, written = self._write(entry_id, decide)
        if written is not None:
            return written.entry, written
        assert before is not None
        return before, None

    @abc.abstractmethod
    def _write(self, entry_id: str, decide: Decision) -> tuple[Entry | None, Change | None]:
        """Atomically: read the entry, decide, write it (or delete it), append the change.

        ``decide`` may raise to refuse, and may run more than once (optimistic retries). A new
        entry is ``admitted`` against its trainer's entries as counted in the same transaction.
        Returns the entry as it was and the change appended (None when nothing was written).
        """

    @abc.abstractmethod
    def _visible(self, trainer: str, fleet: str, after: str, limit: int) -> list[Entry]:
        """Up to ``limit`` entries with id > ``after``, by id: those of ``trainer`` of ``fleet``
        and those shared with ``fleet``."""

    @abc.abstractmethod
    def get(self, entry_id: str) -> Entry | None: ...

    @abc.abstractmethod
    def entries(self) -> Iterator[Entry]:
        """Every entry, for loading an index (not a snapshot: follow the feed from ``head``)."""

    @abc.abstractmethod
    def mark_used(self, entry_ids: Sequence[str]) -> dict[str, int]:
        """Count one use of each entry; the new counts of those still there. Not a change."""

    @abc.abstractmethod
    def head(self) -> str:
        """The revision of the last change (a revision before any when there is none)."""

    @abc.abstractmethod
    def changes(self, after: str, timeout: float) -> list[Change]:
        """The changes after revision ``after``, in order; waits up to ``timeout`` s for one."""

    @abc.abstractmethod
    def ping(self) -> None:
        """Raise when the backend cannot be reached (the service's health check)."""

    @abc.abstractmethod
    def close(self) -> None: ...
