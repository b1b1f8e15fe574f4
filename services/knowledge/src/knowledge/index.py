"""The in-memory similarity index of one process, and the lookup ranking (docs/knowledge.md).

A command is a bag of terms: the word unigrams and bigrams of its normalized form. Similarity is
the cosine of TF-IDF vectors (raw counts, smooth IDF ``ln((1 + n) / (1 + df)) + 1`` over the n
entries held, recomputed as entries come and go), so it lies in [0, 1] and is 1 for the same
normalized command. One lookup is one sparse matrix-vector product, over the rows the asker
may see (or all rows, when those are a large part of them).

Ranking, for the asking trainer of a fleet: only entries they may see (their own, of that
trainer of that fleet, and those shared with their fleet), in the environment asked for if any,
with a score above 0; ordered by score plus ``OWN_BONUS`` for their own entries ("go to the
kitchen" means what *this* trainer meant by it), then by taught count, then id; the first entry
of each formula, k of them. The score returned is the plain similarity.

Rows are appended as entries arrive and held in two CSR matrices: the bulk, and the recent rows
(rebuilt when they change, merged into the bulk when they grow past an eighth of it). Deleted
rows are masked and dropped at the next full rebuild, once they are a quarter of all rows.
"""

from __future__ import annotations

import itertools
import math
import threading
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import DTypeLike, NDArray

from knowledge.entries import ID_LENGTH, Change, ChangeKind, Entry, Query, Scope, normalize

OWN_BONUS = 0.2
_MIN_REBUILD = 1_024


@dataclass(frozen=True)
class Match:
    entry: Entry
    score: float


def terms(command: str) -> list[str]:
    """Unigrams and bigrams of the normalized command."""
    words = normalize(command).split()
    return words + [f"{a} {b}" for a, b in itertools.pairwise(words)]


def smooth_idf(entries: int, df: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.log((1.0 + entries) / (1.0 + df)) + 1.0


class _Column:
    """A 1-d numpy array that grows by doubling; ``values`` is a view of the used part."""

    def __init__(self, dtype: DTypeLike) -> None:
        self._data: NDArray[Any] = np.zeros(64, dtype=dtype)
        self.size = 0

    def append(self, value: float | str) -> int:
        if self.size == len(self._data):
            self._data = np.concatenate([self._data, np.zeros_like(self._data)])
        self._data[self.size] = value
        self.size += 1
        return self.size - 1

    @property
    def values(self) -> NDArray[Any]:
        return self._data[: self.size]


class _Codes:
    """Small integers for strings (trainers, fleets, ...), so masks are numpy comparisons."""

    def __init__(self) -> None:
        self._codes: dict[str, int] = {}

    def __call__(self, name: str) -> int:
        return self._codes.setdefault(name, len(self._codes))

    def find(self, name: str) -> int:
        return self._codes.get(name, -1)


class KnowledgeIndex:
    """Entries by id with their term vectors; ``apply`` follows the feed, ``lookup`` ranks."""

    def __init__(self, entries: Iterable[Entry] = ()) -> None:
        self._lock = threading.Lock()
        self._reset(entries)

    def __len__(self) -> int:
        return len(self._row_of)

    def get(self, entry_id: str) -> Entry | None:
        with self._lock:
            row = self._row_of.get(entry_id)
            return None if row is None else self._entries[row]

    def apply(self, change: Change) -> None:
        with self._lock:
            if change.kind is ChangeKind.DELETE:
                self._remove(change.entry.id)
            else:
                self._upsert(change.entry)

    def lookup(self, query: Query) -> list[Match]:
        with self._lock:
            self._refresh()
            in_fleet = self._fleet.values == self._fleets.find(query.fleet)
            own = in_fleet & (self._trainer.values == self._trainers.find(query.trainer))
            seen = own.copy()
            if query.fleet:
                seen |= self._shared.values & in_fleet
            if query.environment:
                seen &= self._environment.values == self._environments.find(query.environment)
            rows = np.flatnonzero(seen & self._alive.values)
            scores = self._scores(query.command, rows)
            positive = scores > 0
            candidates, scores = rows[positive], scores[positive]
            rank = scores + OWN_BONUS * own[candidates]
            best = self._best(candidates, rank, query.k)
            return [Match(self._entries[candidates[i]], float(scores[i])) for i in best]

    def trusted(self, after: str, limit: int, confirmations: int) -> list[Entry]:
        """Up to ``limit`` entries with an id after ``after``, by id, of every fleet: those
        shared with their fleet and confirmed by at least ``confirmations`` trainers
        (``entries.trusted`` for someone who is not their trainer)."""
        with self._lock:
            ids = self._id.values
            vouched = self._confirmations.values >= confirmations
            rows = np.flatnonzero(
                self._shared.values & self._alive.values & vouched & (ids > after)
            )
            if len(rows) > limit:  # the first ``limit`` by id, without sorting them all
                rows = rows[np.argpartition(ids[rows], limit - 1)[:limit]]
            return [self._entries[row] for row in rows[np.argsort(ids[rows])]]

    # --- ranking ------------------------------------------------------------------------------

    def _best(self, candidates: NDArray[np.intp], rank: NDArray[np.float64], k: int) -> list[int]:
        """Positions in ``candidates`` of the first row of each formula in ranking order, k.

        Sorting is over the best few first (every row ranked at least as high as the
        ``8k + 64``-th, ties included); only when they hold fewer than k formulas over all.
        """
        wanted = 8 * k + 64
        if len(candidates) > wanted:
            threshold = np.partition(rank, len(rank) - wanted)[len(rank) - wanted]
            top = np.flatnonzero(rank >= threshold)
            picked = self._first_per_formula(candidates, rank, top, k)
            if len(picked) == k:
                return picked
        return self._first_per_formula(candidates, rank, np.arange(len(candidates)), k)

    def _first_per_formula(
        self,
        candidates: NDArray[np.intp],
        rank: NDArray[np.float64],
        among: NDArray[np.intp],
        k: int,
    ) -> list[int]:
        rows = candidates[among]
        ids = self._id.values[rows]
        ordered = among[np.lexsort((ids, -self._taught.values[rows], -rank[among]))]
        _, first = np.unique(self._formula.values[candidates[ordered]], return_index=True)
        return [int(i) for i in ordered[np.sort(first)][:k]]

    def _scores(self, command: str, rows: NDArray[np.intp]) -> NDArray[np.float64]:
        """Cosine similarity of ``command`` with each of ``rows`` (ascending).

        When the rows are a small part of the index (the usual case: a trainer sees their own
        entries and their fleet's), only they are multiplied; else the whole matrix is.
        """
        counts: dict[str, int] = {}
        for term in terms(command):
            counts[term] = counts.get(term, 0) + 1
        known = {self._vocabulary[t]: c for t, c in counts.items() if t in self._vocabulary}
        unknown_idf = float(smooth_idf(len(self), np.zeros(1))[0])
        norm = math.sqrt(
            sum((c * self._idf[col]) ** 2 for col, c in known.items())
            + sum(c * c for t, c in counts.items() if t not in self._vocabulary) * unknown_idf**2
        )
        weights = np.zeros(len(self._idf))
        for col, c in known.items():
            weights[col] = c * self._idf[col] ** 2
        (bulk, _), (recent, _) = self._bulk, self._recent
        if len(rows) > len(self._entries) // 4:
            dots = np.concatenate([m @ weights[: m.shape[1]] for m in (bulk, recent)])[rows]
        else:
            split = int(np.searchsorted(rows, self._bulk_rows))
            dots = np.concatenate(
                [
                    bulk[rows[:split]] @ weights[: bulk.shape[1]],
                    recent[rows[split:] - self._bulk_rows] @ weights[: recent.shape[1]],
                ]
            )
        norms = self._norms[rows]
        with np.errstate(divide="ignore", invalid="ignore"):
            scores = np.where(norms > 0, dots / (norms * norm), 0.0)
        return np.minimum(scores, 1.0)

    # --- maintenance --------------------------------------------------------------------------

    def _reset(self, entries: Iterable[Entry]) -> None:
        self._vocabulary: dict[str, int] = {}
        self._df = _Column(np.float64)
        self._row_of: dict[str, int] = {}
        self._entries: list[Entry] = []  # by row; a deleted row keeps its last entry
        self._row_terms: list[NDArray[np.int64]] = []
        self._row_counts: list[NDArray[np.float64]] = []
        self._trainers, self._fleets, self._environments, self._formulas = (
            _Codes(),
            _Codes(),
            _Codes(),
            _Codes(),
        )
        self._trainer, self._fleet = _Column(np.int32), _Column(np.int32)
        self._environment, self._formula = _Column(np.int32), _Column(np.int32)
        self._shared, self._alive = _Column(np.bool_), _Column(np.bool_)
        self._taught = _Column(np.int64)
        self._confirmations = _Column(np.int32)
        self._id = _Column(np.dtype(f"U{ID_LENGTH}"))  # ties are broken by id
        self._dead = 0
        self._bulk_rows = 0
        self._bulk = self._matrix(0, 0)
        self._recent = self._matrix(0, 0)
        self._stale = True
        for entry in entries:
            self._upsert(entry)

    def _upsert(self, entry: Entry) -> None:
        row = self._row_of.get(entry.id)
        if row is None:
            self._add(entry)
            return
        # the command, formula, environment, trainer and fleet stay: only metadata changes
        self._entries[row] = entry
        self._shared.values[row] = entry.scope is Scope.FLEET
        self._taught.values[row] = entry.taught_count
        self._confirmations.values[row] = len(entry.confirmations)

    def _add(self, entry: Entry) -> None:
        counts: dict[int, int] = {}
        for term in terms(entry.command):
            if term not in self._vocabulary:
                self._vocabulary[term] = self._df.append(0.0)
            col = self._vocabulary[term]
            counts[col] = counts.get(col, 0) + 1
        cols = np.fromiter(counts, dtype=np.int64, count=len(counts))
        self._df.values[cols] += 1
        self._row_terms.append(cols)
        self._row_counts.append(np.fromiter(counts.values(), dtype=np.float64, count=len(counts)))
        self._row_of[entry.id] = len(self._entries)
        self._entries.append(entry)
        self._trainer.append(self._trainers(entry.trainer))
        self._fleet.append(self._fleets(entry.fleet))
        self._environment.append(self._environments(entry.environment))
        self._formula.append(self._formulas(entry.formula))
        self._shared.append(entry.scope is Scope.FLEET)
        self._alive.append(True)
        self._taught.append(entry.taught_count)
        self._confirmations.append(len(entry.confirmations))
        self._id.append(entry.id)
        self._stale = True

    def _remove(self, entry_id: str) -> None:
        row = self._row_of.pop(entry_id, None)
        if row is None:
            return
        self._df.values[self._row_terms[row]] -= 1
        self._alive.values[row] = False
        self._dead += 1
        self._stale = True

    def _refresh(self) -> None:
        """Bring matrices, IDF and row norms up to date before a lookup."""
        if not self._stale:
            return
        rows = len(self._entries)
        if self._dead > max(_MIN_REBUILD, rows // 4):
            self._reset(
                [e for e, alive in zip(self._entries, self._alive.values, strict=True) if alive]
            )
            rows = len(self._entries)
        if rows - self._bulk_rows > max(_MIN_REBUILD, self._bulk_rows // 8):
            self._bulk, self._bulk_rows = self._matrix(0, rows), rows
        self._recent = self._matrix(self._bulk_rows, rows)
        self._idf = smooth_idf(len(self), self._df.values)
        squared_idf = self._idf**2
        self._norms = np.sqrt(
            np.concatenate(
                [sq @ squared_idf[: sq.shape[1]] for _, sq in (self._bulk, self._recent)]
            )
        )
        self._stale = False

    def _matrix(self, start: int, stop: int) -> tuple[sp.csr_matrix, sp.csr_matrix]:
        """Rows ``start:stop`` over the vocabulary known now: counts, and squared counts."""
        cols = self._row_terms[start:stop]
        lengths = np.fromiter((len(c) for c in cols), dtype=np.int64, count=len(cols))
        indptr = np.concatenate([[0], np.cumsum(lengths)])
        if cols:
            indices, data = np.concatenate(cols), np.concatenate(self._row_counts[start:stop])
        else:
            indices, data = np.zeros(0, dtype=np.int64), np.zeros(0)
        shape = (stop - start, len(self._vocabulary))
        return (
            sp.csr_matrix((data, indices, indptr), shape=shape),
            sp.csr_matrix((data**2, indices, indptr), shape=shape),
        )
