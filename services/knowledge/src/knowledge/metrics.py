"""The knowledge service's figures (``ling.metrics`` serves them): entries, lookups, the feed."""

from __future__ import annotations

from collections.abc import Callable, Iterator

from prometheus_client import REGISTRY, Counter, Histogram
from prometheus_client.core import GaugeMetricFamily, Metric
from prometheus_client.registry import Collector

from ling.metrics import LATENCY_BUCKETS

LOOKUPS = Counter(
    "knowledge_lookups_total",
    "Lookups, by result: hit (at least one match), miss.",
    ["result"],
)
FEED_LAG = Histogram(
    "knowledge_change_feed_lag_seconds",
    "From a change's write (its entry's update time) to this replica's index holding it; "
    "deletes are not timed (their entry keeps its last update time).",
    buckets=LATENCY_BUCKETS,
)


class Entries(Collector):
    """``knowledge_entries``: the entries this replica's index holds, read when scraped."""

    def __init__(self) -> None:
        self._count: Callable[[], int] = lambda: 0

    def track(self, count: Callable[[], int]) -> None:
        self._count = count

    def collect(self) -> Iterator[Metric]:
        yield GaugeMetricFamily(
            "knowledge_entries", "Entries this replica's index holds.", value=self._count()
        )


ENTRIES = Entries()
REGISTRY.register(ENTRIES)
