"""The translator's figures (``ling.metrics`` serves them): translations, the model, learning."""

from __future__ import annotations

from collections.abc import Callable, Iterator

from prometheus_client import REGISTRY, Counter, Gauge, Histogram
from prometheus_client.core import GaugeMetricFamily, Metric
from prometheus_client.registry import Collector

from ling.metrics import LATENCY_BUCKETS

TRANSLATE_SECONDS = Histogram(
    "translator_translate_seconds",
    "One translation (gRPC or the bus): lifting, the beam search, the candidates.",
    buckets=LATENCY_BUCKETS,
)
TRANSLATIONS = Counter(
    "translator_translations_total",
    "Translations, by result: ok; unknown_place (an instruction naming a place the request's "
    "propositions lack); error (a request refused).",
    ["result"],
)
BEAM_SIZE = Gauge("translator_beam_size", "The width of the last translation's beam.")
LEARNING_JOBS = Counter(
    "translator_learning_jobs_total",
    "Rounds of learning taught pairs, by result: done (a new model serves), failed.",
    ["result"],
)


class ModelInfo(Collector):
    """``translator_model_info{version}``: the version that serves now, read when scraped."""

    def __init__(self) -> None:
        self._version: Callable[[], int] | None = None

    def track(self, version: Callable[[], int]) -> None:
        self._version = version

    def collect(self) -> Iterator[Metric]:
        info = GaugeMetricFamily(
            "translator_model_info", "The model version that serves (always 1).", labels=["version"]
        )
        if self._version is not None:
            info.add_metric([str(self._version())], 1)
        yield info


MODEL = ModelInfo()
REGISTRY.register(MODEL)
