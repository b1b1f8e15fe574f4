"""Lookup as a plain Python linear scan: the index's scores and ranking, written the obvious way.

The executable specification of ``index.KnowledgeIndex.lookup``: the tests check the index
against it, and ``bench/knowledge_lookup.py`` times it next to the index.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable

from knowledge.entries import Entry, Query, Scope, owns
from knowledge.index import OWN_BONUS, Match, terms


class LinearScan:
    """Term counts per entry and document frequencies, computed once; a scan per lookup."""

    def __init__(self, entries: Iterable[Entry]) -> None:
        self.entries = [(entry, Counter(terms(entry.command))) for entry in entries]
        self.df = Counter(term for _, counts in self.entries for term in counts)

    def idf(self, term: str) -> float:
        return math.log((1 + len(self.entries)) / (1 + self.df[term])) + 1

    def lookup(self, query: Query) -> list[Match]:
        asked = Counter(terms(query.command))
        asked_norm = math.sqrt(sum((c * self.idf(t)) ** 2 for t, c in asked.items()))
        ranked = []
        for entry, counts in self.entries:
            own = owns(entry, query.trainer, query.fleet)
            shared = entry.scope is Scope.FLEET and bool(query.fleet) and entry.fleet == query.fleet
            if not (own or shared) or query.environment not in ("", entry.environment):
                continue
            dot = sum(c * counts[t] * self.idf(t) ** 2 for t, c in asked.items() if t in counts)
            if dot <= 0:
                continue
            norm = math.sqrt(sum((c * self.idf(t)) ** 2 for t, c in counts.items()))
            score = min(1.0, dot / (norm * asked_norm))
            ranked.append((-(score + OWN_BONUS * own), -entry.taught_count, entry.id, score, entry))
        ranked.sort(key=lambda r: r[:3])
        matches: list[Match] = []
        formulas: set[str] = set()
        for *_, score, entry in ranked:
            if entry.formula not in formulas and len(matches) < query.k:
                formulas.add(entry.formula)
                matches.append(Match(entry, score))
        return matches
