"""The fleet's figures as ``ling status`` and ``ling top`` show them, from each instance's
metrics (the Prometheus text exposition it answers on ``ling/v1/metrics/<service>/<instance>``).

Pure: a ``Reading`` is one exposition parsed at one moment; ``row`` turns a reading (and, for
rates, the one before it) into a table row; ``table`` lines rows up; ``fleet_table`` does both
for every instance heard. A series an instance does
not expose shows as ``-``: a service of another version may count other things. A metric that
is declared but has no sample yet (a labelled counter before its first count) is 0, not ``-``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

from prometheus_client.parser import text_string_to_metric_families

#: gRPC's own health checks (every probe, ``ling status`` too) would drown the calls that matter.
HEALTH = "grpc.health.v1.Health"
COLUMNS = ("SERVICE", "INSTANCE", "VERSION", "UPTIME", "gRPC CALLS", "ERRORS", "FIGURES")
MISSING = "-"

LEGEND = """
One row per service instance whose liveliness token is on the bus (a robot's instance is its
id; a service's is host-pid), from the metrics it answers on ling/v1/metrics/SERVICE/INSTANCE:
  VERSION     the service's installed version      UPTIME  since its process started
  gRPC CALLS  calls answered since it started, health checks left out (a robot serves none)
  ERRORS      those of them answered with a code other than OK
  FIGURES     learner: sessions by status, steps the robots took, robots it hears;
              translator: translations, their median latency (p50, from the histogram's
              buckets, since it started), the model's version;
              knowledge: entries, lookups and the share of them that found an entry;
              robot-adapter: actions done, blocked and timed out, the simulation's real-time
              factor (simulated seconds per wall second; "-" until a command moved the
              simulation, and always for a grid body)
"-": the instance does not count that figure (another version); "no metrics": it did not
answer in time. "(1.5/s)": the rate since the frame before (ling top only).
"""

Labels = Mapping[str, str]


def _everything(_: Labels) -> bool:
    return True


@dataclass(frozen=True)
class Reading:
    """One instance's metrics at ``at`` (wall-clock seconds, when they arrived): each sample's
    labels and value by sample name, and the sample names its declared metrics may have."""

    at: float
    samples: Mapping[str, Sequence[tuple[Labels, float]]]
    declared: frozenset[str]

    def total(self, name: str, keep: Callable[[Labels], bool] = _everything) -> float | None:
        """The sum of the samples ``name`` whose labels ``keep`` keeps; None if not declared."""
        if name not in self.declared:
            return None
        return sum(value for labels, value in self.samples.get(name, ()) if keep(labels))

    def label(self, name: str, label: str) -> str | None:
        """``label`` of the first sample ``name`` (an info gauge's version, say)."""
        for labels, _ in self.samples.get(name, ()):
            if label in labels:
                return labels[label]
        return None

    def buckets(self, histogram: str) -> list[tuple[float, float]]:
        """A histogram's cumulative buckets (upper bound, count), +Inf last."""
        return sorted(
            (float(labels["le"]), value)
            for labels, value in self.samples.get(f"{histogram}_bucket", ())
        )


def parse(text: str, at: float) -> Reading:
    """The exposition ``text`` received at ``at``; ValueError if it is not one."""
    samples: dict[str, list[tuple[Labels, float]]] = {}
    declared: set[str] = set()
    for family in text_string_to_metric_families(text):
        # the parser names a counter's family without its _total, a histogram's without _bucket
        declared.update({family.name, f"{family.name}_total", f"{family.name}_bucket"})
        for sample in family.samples:
            declared.add(sample.name)
            samples.setdefault(sample.name, []).append((sample.labels, sample.value))
    return Reading(at, samples, frozenset(declared))


def quantile(q: float, buckets: Sequence[tuple[float, float]]) -> float | None:
    """The ``q`` quantile of a histogram's cumulative ``buckets``, interpolated linearly within
    its bucket as Prometheus's histogram_quantile does; None without observations. In the +Inf
    bucket it is the highest finite bound: nothing says more."""
    if not buckets or buckets[-1][1] <= 0:
        return None
    rank = q * buckets[-1][1]
    at = next(i for i, (_, seen) in enumerate(buckets) if seen >= rank)  # the last holds all
    bound, seen = buckets[at]
    lower, below = buckets[at - 1] if at else (0.0, 0.0)
    if math.isinf(bound):
        return lower
    return lower + (bound - lower) * (rank - below) / (seen - below)


def rate(
    before: Reading | None,
    after: Reading,
    name: str,
    keep: Callable[[Labels], bool] = _everything,
) -> float | None:
    """Per second, how much the counter ``name`` grew from ``before`` to ``after``; None without
    both. A counter that went down was reset (its process restarted): it grew by its value."""
    if before is None or after.at <= before.at:
        return None
    old, new = before.total(name, keep), after.total(name, keep)
    if old is None or new is None:
        return None
    grown = new - old if new >= old else new
    return grown / (after.at - before.at)


def duration(seconds: float) -> str:
    """Seconds for a person: 42s, 3m12s, 2h05m, 3d04h."""
    whole = max(0, int(seconds))
    minutes, secs = divmod(whole, 60)
    hours, minutes = divmod(minutes, 60)
    days, hours = divmod(hours, 24)
    if days:
        return f"{days}d{hours:02d}h"
    if hours:
        return f"{hours}h{minutes:02d}m"
    if minutes:
        return f"{minutes}m{secs:02d}s"
    return f"{secs}s"


def latency(seconds: float | None) -> str:
    if seconds is None:
        return MISSING
    if seconds < 1:
        return f"{seconds * 1000:.3g}ms"
    return f"{seconds:.3g}s"


def count(value: float | None) -> str:
    return MISSING if value is None else f"{value:.0f}"


def per_second(value: float | None) -> str:
    """`` (1.5/s)`` after a count when there is a rate (``ling top``), else nothing."""
    return "" if value is None else f" ({value:.3g}/s)"


def _grpc(labels: Labels) -> bool:
    return labels.get("grpc_service") != HEALTH


def _failed(labels: Labels) -> bool:
    return _grpc(labels) and labels.get("grpc_code") != "OK"


def _learner(now: Reading, before: Reading | None) -> str:
    steps = count(now.total("learner_steps_total"))
    sessions = "sessions -"
    if "learner_sessions" in now.declared:
        by_status = [
            f"{labels.get('status', '?')} {value:.0f}"
            for labels, value in now.samples.get("learner_sessions", ())
            if value
        ]
        sessions = "sessions " + (", ".join(by_status) or "0")
    return (
        f"{sessions}; steps {steps}{per_second(rate(before, now, 'learner_steps_total'))}; "
        f"robots {count(now.total('learner_robots_present'))}"
    )


def _translator(now: Reading, before: Reading | None) -> str:
    done = now.total("translator_translations_total")
    p50 = quantile(0.5, now.buckets("translator_translate_seconds"))
    return (
        f"translations {count(done)}"
        f"{per_second(rate(before, now, 'translator_translations_total'))}; "
        f"p50 {latency(p50)}; model {now.label('translator_model_info', 'version') or MISSING}"
    )


def _knowledge(now: Reading, before: Reading | None) -> str:
    lookups = now.total("knowledge_lookups_total")
    hits = now.total("knowledge_lookups_total", lambda labels: labels.get("result") == "hit")
    ratio = f", {hits / lookups:.0%} hit" if lookups and hits is not None else ""
    return (
        f"entries {count(now.total('knowledge_entries'))}; lookups {count(lookups)}"
        f"{per_second(rate(before, now, 'knowledge_lookups_total'))}{ratio}"
    )


def _robot(now: Reading, before: Reading | None) -> str:
    def actions(result: str) -> str:
        return count(
            now.total("robot_adapter_actions_total", lambda labels: labels.get("result") == result)
        )

    factor = now.total("robot_adapter_real_time_factor")
    return (
        f"actions done {actions('done')}, blocked {actions('blocked')}, timed out "
        f"{actions('timed_out')}{per_second(rate(before, now, 'robot_adapter_actions_total'))}; "
        f"real time {f'{factor:.3g}x' if factor else MISSING}"  # 0: nothing moved it yet
    )


#: Each kind of service's key figures, by its name on the bus.
FIGURES: Mapping[str, Callable[[Reading, Reading | None], str]] = {
    "learner": _learner,
    "translator": _translator,
    "knowledge": _knowledge,
    "robot-adapter": _robot,
}


def row(service: str, instance: str, now: Reading | None, before: Reading | None) -> list[str]:
    """One instance's cells under ``COLUMNS``; rates (per second) when ``before`` is given."""
    if now is None:
        return [service, instance, MISSING, MISSING, MISSING, MISSING, "no metrics"]
    started = now.total("process_start_time_seconds")
    calls = now.total("grpc_server_handled_total", _grpc)
    figures = FIGURES.get(service)
    return [
        service,
        instance,
        now.label("ling_service_info", "version") or MISSING,
        MISSING if started is None else duration(now.at - started),
        count(calls) + per_second(rate(before, now, "grpc_server_handled_total", _grpc)),
        count(now.total("grpc_server_handled_total", _failed)),
        figures(now, before) if figures else "",
    ]


def table(rows: Sequence[Sequence[str]]) -> str:
    """``rows`` under ``COLUMNS``, each column as wide as its widest cell."""
    lines = [COLUMNS, *rows]
    widths = [max(len(line[i]) for line in lines) for i in range(len(COLUMNS) - 1)]

    def aligned(line: Sequence[str]) -> str:
        cells = [cell.ljust(width) for cell, width in zip(line, widths, strict=False)]
        return "  ".join([*cells, line[-1]]).rstrip()  # the last, free text, as it is

    return "\n".join(aligned(line) for line in lines)


def fleet_table(
    readings: Mapping[str, Reading | None], before: Mapping[str, Reading | None] | None = None
) -> str:
    """The table of ``readings`` by liveliness token (``service/instance``), None where an
    instance did not answer; rates against the readings ``before`` when given."""
    rows = []
    for token, reading in readings.items():
        service, _, instance = token.partition("/")
        rows.append(row(service, instance, reading, (before or {}).get(token)))
    return table(rows)
