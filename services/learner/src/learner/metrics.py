"""The learner's figures (``ling.metrics`` serves them): sessions, steps, feedback, learning.

Sessions by status and robots present are read from the manager when scraped (``Sessions``),
so that they are never out of step with it; the rest are counted where they happen.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping

from prometheus_client import REGISTRY, Counter, Histogram
from prometheus_client.core import GaugeMetricFamily, Metric
from prometheus_client.registry import Collector

from learner.session import Status
from ling.metrics import LATENCY_BUCKETS

STEPS = Counter("learner_steps_total", "Actions the robots executed for sessions.")
STEP_SECONDS = Histogram(
    "learner_step_seconds",
    "One step: the decision, the action to the robot, its result.",
    buckets=LATENCY_BUCKETS,
)
FEEDBACK = Counter(
    "learner_feedback_total",
    "Feedback credited, by kind: praise, blame, neutral, instruction, answer (to a question).",
    ["kind"],
)
FEEDBACK_REFUSED = Counter(
    "learner_feedback_refused_total",
    "Feedback not credited, by reason: late (about a step past the trainer's reaction or the "
    "session's memory), wrong_step (not taken, or not shown yet), not_asked (an answer while "
    "the robot asks nothing), not_running.",
    ["reason"],
)
HYPOTHESES = Histogram(
    "learner_hypotheses",
    "Hypotheses a session starts with (templates, translations, knowledge).",
    buckets=(1, 2, 5, 10, 20, 50, 100, 200, 500, 1000),
)
CHECKPOINT_SECONDS = Histogram(
    "learner_checkpoint_seconds", "Writing one session to the store.", buckets=LATENCY_BUCKETS
)
TASKS_LEARNED = Counter("learner_tasks_learned_total", "Sessions that ended with a learned task.")
FEEDBACK_PER_LEARNED_TASK = Histogram(
    "learner_feedback_per_learned_task",
    "Feedback signals a learned task took, over its session.",
    buckets=(0, 1, 2, 5, 10, 20, 50, 100, 200),
)


def feedback_kind(value: float) -> str:
    return "praise" if value > 0 else "blame" if value < 0 else "neutral"


class Sessions(Collector):
    """``learner_sessions`` by status and ``learner_robots_present``, read when scraped from
    what ``track`` was given (zeros before)."""

    def __init__(self) -> None:
        self._statuses: Callable[[], Mapping[Status, int]] = dict
        self._robots: Callable[[], int] = lambda: 0

    def track(
        self, statuses: Callable[[], Mapping[Status, int]], robots: Callable[[], int]
    ) -> None:
        self._statuses, self._robots = statuses, robots

    def collect(self) -> Iterator[Metric]:
        counts = self._statuses()
        sessions = GaugeMetricFamily(
            "learner_sessions", "Sessions this learner drives, by status.", labels=["status"]
        )
        for status in Status:
            sessions.add_metric([status.value], counts.get(status, 0))
        yield sessions
        yield GaugeMetricFamily(
            "learner_robots_present",
            "Robots whose liveliness token this learner hears.",
            value=self._robots(),
        )


SESSIONS = Sessions()
REGISTRY.register(SESSIONS)
