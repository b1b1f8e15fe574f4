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
    "Rounds of learning taught pairs, by result: done (a new model serves), failed, unsaved "
    "(served, but it could not be written to disk).",
    ["result"],
)


class ModelInfo(Collector):
    """``translator_model_info{version,base}``: the model that serves now (its version, and the
    checkpoint it was fine-tuned from), read when scraped."""

    def __init__(self) -> None:
        self._model: Callable[[], tuple[int, str]] | None = None

    def track(self, model: Callable[[], tuple[int, str]]) -> None:
        self._model = model

    def collect(self) -> Iterator[Metric]:
        info = GaugeMetricFamily(
            "translator_model_info",
            "The model that serves (always 1): its version and base checkpoint.",
            labels=["version", "base"],
        )
        if self._model is not None:
            version, base = self._model()
            info.add_metric([str(version), base], 1)
        yield info


MODEL = ModelInfo()
REGISTRY.register(MODEL)
