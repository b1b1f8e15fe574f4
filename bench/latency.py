"""One row of a latency table, shared by the benchmarks that time calls side by side."""

from __future__ import annotations

import statistics


def row(name: str, times: list[float], reference: float) -> str:
    """A markdown row: calls, p50 and p99 in ms, and p50 against ``reference`` (ms)."""
    ms = sorted(t * 1e3 for t in times)
    p50, p99 = statistics.median(ms), ms[int(0.99 * (len(ms) - 1))]
    return f"| {name} | {len(ms)} | {p50:.2f} | {p99:.2f} | {p50 / reference:.2f}x |"
