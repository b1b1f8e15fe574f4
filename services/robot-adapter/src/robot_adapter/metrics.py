"""The robot adapter's figures (``ling.metrics`` serves them): what its body did, how fast."""

from __future__ import annotations

from prometheus_client import Counter, Gauge, Histogram

from ling.metrics import LATENCY_BUCKETS

ACTIONS = Counter(
    "robot_adapter_actions_total",
    "Commands answered, by result: done, blocked, timed_out, refused.",
    ["result"],
)
ACTION_SECONDS = Histogram(
    "robot_adapter_action_seconds",
    "Wall time the body took to execute one command.",
    buckets=LATENCY_BUCKETS,
)
REAL_TIME_FACTOR = Gauge(
    "robot_adapter_real_time_factor",
    "Simulated seconds per wall second of the last command that moved the simulation "
    "(above 1: faster than real time).",
)
