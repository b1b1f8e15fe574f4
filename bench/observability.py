"""What metrics and tracing cost: the fleet with both off and with both on, side by side.

Two fleets as ``ling up`` runs them (knowledge, translator, a grid robot adapter, the learner:
every service its own process, insecure, each fleet with its own router on loopback) run at
once and are measured in alternating rounds, so that drift on the machine hits both alike:

- off: ``LING_METRICS_ADDRESS=off`` and no ``OTEL_*`` variable (no HTTP endpoint, no tracer
  provider; the counters still count in process, and the spans only pass a context on);
- on: ``LING_METRICS_ADDRESS=127.0.0.1:0`` with a scraper thread here reading every service's
  ``/metrics`` once a second (as Prometheus would; the URL from the service's log line), and
  ``OTEL_TRACES_EXPORTER=otlp`` to a trace sink in this process (``ling_tools.trace_sink``),
  sampled with ``parentbased_traceidratio`` at 0.1 (``--sampled``), batches sent every second
  (``--metrics-only``: no tracing, to tell the two apart).

Each round, both fleets (their order alternating) are measured two ways: gRPC ``Translate``
(k = 5) to the translator alone, the five commands of ``bench/translator_service.py`` over and
over; and the steps of one episode of a training session (the robot put in the round's cell by
Replace, then steps without pause until the episode's end, where the session waits), timed on
the router as each command and result pass it: command -> result is the robot's part, result
-> next command the learner's (``bench/session_latency.py``'s measure), both together a step.
Without feedback a training session never finishes (Finish restarts it), so each fleet keeps
one session and the rounds are its episodes. The scraper runs only while its fleet is
measured: its reads would otherwise load the machine under the other fleet. Also the cost of
one counter increment, one histogram observation and one span without a provider in this
process, which the "off" column still pays, and of a span of the SDK's tracer (what "on"
pays), sampled out and sampled.
"""

from __future__ import annotations

import argparse
import itertools
import random
import re
import shutil
import statistics
import threading
import time
import timeit
import urllib.request
from collections.abc import Callable, Iterator, Sequence
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import zenoh
from opentelemetry import trace
from opentelemetry.sdk.trace import ReadableSpan, TracerProvider
from opentelemetry.sdk.trace.export import BatchSpanProcessor, SpanExporter, SpanExportResult
from opentelemetry.sdk.trace.sampling import ALWAYS_OFF, ALWAYS_ON, Sampler
from prometheus_client import CollectorRegistry, Counter, Histogram
from translator_service import COMMANDS, PROPOSITIONS, timed

from ling import tracing
from ling.bus import robot_key
from ling.env import LIVING_ROOM, Cell
from ling.learner.v1 import learner_pb2
from ling.metrics import LATENCY_BUCKETS
from ling.robot.v1 import robot_pb2
from ling.translator.v1 import translator_pb2
from ling.waiting import poll
from ling_client import ChannelSettings, LearnerClient, TranslatorClient
from ling_tools.launcher import FleetPlan, Launcher, free_port, router
from ling_tools.trace_sink import ReceivedSpan, TraceSink

ROBOT = "bench-1"
TAUGHT = ("go to the window", "go to the fridge", "go to the window then go to the fridge")
SKIPPED = 5  # a session's first steps, not timed (its thread and the robot warming up)
WAITING = learner_pb2.SESSION_STATUS_WAITING
QUIET_S = 1.0  # no command for this long: the episode is over
STEP = "learner step, command -> next command"
ROBOT_PART = "robot: command -> result"
LEARNER_PART = "learner: result -> next command"
TRANSLATE = "gRPC Translate (k = 5)"
SERVING = re.compile(r"serving metrics on (http://\S+)")
TRANSLATE_SPAN = (
    translator_pb2.DESCRIPTOR.services_by_name["TranslatorService"].full_name + "/Translate"
)


@dataclass
class Sizes:
    rounds: int
    steps: int  # timed steps per round and fleet
    passes: int  # passes over the five commands per round and fleet


class Scraper(threading.Thread):
    """Reads every URL once a second while ``active`` is set, as Prometheus scrapes."""

    def __init__(self, urls: list[str]) -> None:
        super().__init__(name="scraper", daemon=True)
        self.urls = urls
        self.active = threading.Event()
        self.stopped = threading.Event()
        self.scrapes = 0
        self.failures = 0
        self.bytes = 0

    def run(self) -> None:
        while self.active.wait() and not self.stopped.is_set():
            began = time.monotonic()
            for url in self.urls:
                try:
                    with urllib.request.urlopen(url, timeout=2) as answer:
                        self.bytes += len(answer.read())
                    self.scrapes += 1
                except OSError:
                    self.failures += 1
            self.stopped.wait(max(0.0, 1.0 - (time.monotonic() - began)))

    def stop(self) -> None:
        self.stopped.set()
        self.active.set()  # wakes it to see that it is stopped
        self.join()


class Passing:
    """The robot's commands and results as the router sees them pass: when, by sequence."""

    def __init__(self, session: zenoh.Session) -> None:
        self.commands: dict[tuple[str, int], float] = {}
        self.results: dict[tuple[str, int], float] = {}
        self.last = 0.0  # when the latest command passed
        self._lock = threading.Lock()  # the subscribers' callbacks run on Zenoh's threads
        self._subscribers = [
            session.declare_subscriber(robot_key(ROBOT, "action"), self._command),
            session.declare_subscriber(robot_key(ROBOT, "result"), self._result),
        ]

    def _command(self, sample: zenoh.Sample) -> None:
        now = time.perf_counter()
        command = robot_pb2.ActionCommand.FromString(sample.payload.to_bytes())
        with self._lock:
            self.commands[command.session_id, command.sequence] = now
            self.last = now

    def _result(self, sample: zenoh.Sample) -> None:
        now = time.perf_counter()
        result = robot_pb2.ActionResult.FromString(sample.payload.to_bytes())
        with self._lock:
            self.results[result.session_id, result.sequence] = now

    def sequences(self, session_id: str) -> list[int]:
        """The numbers of the session's commands that passed, in order."""
        with self._lock:
            return sorted(seq for sid, seq in self.commands if sid == session_id)

    def timings(self, session_id: str, episode: list[int]) -> tuple[list[float], list[float]]:
        """The robot's (command -> result) and the learner's (result -> next command) seconds
        of an episode's steps (its commands' numbers), but for its first few."""
        sequences = episode[SKIPPED:]
        robot, learner = [], []
        for seq, following in itertools.pairwise(sequences):
            result = self.results[session_id, seq]
            robot.append(result - self.commands[session_id, seq])
            learner.append(self.commands[session_id, following] - result)
        return robot, learner


@dataclass
class Fleet:
    """One configuration's fleet: its plan, processes, clients and what was measured."""

    name: str
    plan: FleetPlan
    launcher: Launcher
    passing: Passing
    learner: LearnerClient
    translator: TranslatorClient
    scraper: Scraper | None
    episode_steps: int
    session_id: str = ""
    times: dict[str, list[float]] = field(default_factory=dict)
    translations: int = 0  # every Translate call, warm-ups too

    @contextmanager
    def measured(self) -> Iterator[None]:
        if self.scraper is not None:
            self.scraper.active.set()
        try:
            yield
        finally:
            if self.scraper is not None:
                self.scraper.active.clear()

    def record(self, metric: str, times: list[float]) -> None:
        self.times.setdefault(metric, []).extend(times)

    def start(self, command: str) -> None:
        """A training session of ``command`` (its first episode a warm-up, not timed)."""
        request = learner_pb2.StartTaskRequest(
            robot_id=ROBOT, command=command, trainer="bench", training_mode=True
        )
        self.session_id = self.learner.start_task(request, timeout=120).session_id
        self._waited(0)

    def episode(self, cell: Cell, timed_round: bool) -> None:
        """The robot put in ``cell`` (Replace): an episode of ``episode_steps`` steps, timed
        after the first few, until the session waits again (no pause between steps)."""
        sid = self.session_id
        before = len(self.passing.sequences(sid))
        self.learner.replace(sid, cell, timeout=60)
        self._waited(before)
        if timed_round:
            robot, learner = self.passing.timings(sid, self.passing.sequences(sid)[before:])
            self.record(STEP, [a + b for a, b in zip(robot, learner, strict=True)])
            self.record(ROBOT_PART, robot)
            self.record(LEARNER_PART, learner)

    def _waited(self, before: int) -> None:
        """Returns once the session took its episode's steps and waits for a Replace."""
        sid = self.session_id

        def done(_: float) -> bool | None:
            taken = len(self.passing.sequences(sid)) - before
            quiet = time.perf_counter() - self.passing.last > QUIET_S  # an episode ended early
            return True if taken > 0 and (taken >= self.episode_steps or quiet) else None

        if poll(done, timeout=600, interval=0.02) is None:
            raise RuntimeError(f"{self.name}: the episode took more than 600 s")

        def waiting(_: float) -> bool | None:
            status = self.learner.get_session(sid, timeout=10).status
            return True if status == WAITING else None

        if poll(waiting, timeout=60, interval=0.05) is None:
            raise RuntimeError(f"{self.name}: session {sid} not waiting after its episode")

    def translate(self, passes: int, timed_round: bool) -> None:
        def call(text: str) -> object:
            request = translator_pb2.TranslateRequest(text=text, propositions=PROPOSITIONS, top_k=5)
            return self.translator.translate(request)

        times = timed(call, passes, COMMANDS)
        self.translations += len(times) + len(COMMANDS)  # with timed's warm-up pass
        if timed_round:
            self.record(TRANSLATE, times)


def plan_of(
    name: str, var: Path, model: Path, episode_steps: int, observed: dict[str, str]
) -> FleetPlan:
    """An insecure fleet on free ports, one grid robot, ``observed`` in every service."""
    learner = {
        "LING_LEARNER_STEP_SECONDS": "0",
        "LING_LEARNER_EPISODE_STEPS": str(episode_steps),
    }
    translator = {"LING_TRANSLATOR_CHECKPOINT": str(model.resolve())}
    own = {"learner": learner, "translator": translator}
    return FleetPlan(
        var=var / name,
        zenoh=f"tcp/127.0.0.1:{free_port()}",
        ports={service: free_port() for service in ("translator", "knowledge", "learner")},
        robots=(ROBOT,),
        body="grid",
        insecure=True,
        extra={
            module: {**observed, **own.get(module, {})}
            for module in ("knowledge", "translator", "robot_adapter", "learner")
        },
    )


def started(
    stack: ExitStack, name: str, plan: FleetPlan, episode_steps: int, scraped: bool
) -> Fleet:
    """The fleet of ``plan`` up, its clients open; everything closed with ``stack``."""
    stack.callback(plan.claim().release)
    session = stack.enter_context(router(plan))
    launcher = Launcher(plan.var / "logs", session)
    stack.callback(launcher.stop)
    passing = Passing(session)
    urls = []
    for service in plan.services():
        launcher.start(service, timeout=600)
        if scraped:
            found = SERVING.search((launcher.logs / service.log_name).read_text())
            if found is None:
                raise RuntimeError(f"{service.name} logged no 'serving metrics on' line")
            urls.append(found[1])
    scraper = None
    if scraped:
        scraper = Scraper(urls)
        scraper.start()
        stack.callback(scraper.stop)
    channel = ChannelSettings()
    learner = stack.enter_context(LearnerClient(plan.address("learner"), channel))
    translator = stack.enter_context(TranslatorClient(plan.address("translator"), channel))
    return Fleet(name, plan, launcher, passing, learner, translator, scraper, episode_steps)


def quantiles(times: list[float]) -> dict[str, float]:
    """p50, p90 and p99 in ms (the nearest rank below, as ``bench/latency.py``)."""
    ms = sorted(t * 1e3 for t in times)
    return {
        "p50": statistics.median(ms),
        "p90": ms[int(0.90 * (len(ms) - 1))],
        "p99": ms[int(0.99 * (len(ms) - 1))],
    }


def per_call_ns(call: Callable[[], object], number: int) -> float:
    """The best of five runs of ``number`` calls, ns a call."""
    return min(timeit.repeat(call, number=number, repeat=5)) / number * 1e9


class Discarding(SpanExporter):
    """An exporter that drops what it gets: the batch processor's thread, not the network."""

    def export(self, spans: Sequence[ReadableSpan]) -> SpanExportResult:
        return SpanExportResult.SUCCESS


def per_span_ns(sampler: Sampler, number: int) -> float:
    """One span of an SDK tracer with ``sampler`` (batched to ``Discarding``), ns."""
    provider = TracerProvider(sampler=sampler, shutdown_on_exit=False)
    provider.add_span_processor(BatchSpanProcessor(Discarding()))
    tracer = provider.get_tracer("bench")

    def one() -> None:
        with tracer.start_as_current_span("bench", record_exception=True):
            pass

    try:
        return per_call_ns(one, number)
    finally:
        provider.shutdown()


def always_paid(number: int) -> list[tuple[str, float]]:
    """What a service pays with everything off: prometheus-client's counters always count,
    and the code's spans still run (``ling.tracing.span`` without a provider passes a context
    on); and, beside them, the API's no-op span and the SDK's, sampled out and sampled."""
    registry = CollectorRegistry()
    counter = Counter("bench_total", "a counter", registry=registry)
    labelled = Counter("bench_labelled_total", "a labelled counter", ["result"], registry=registry)
    histogram = Histogram(
        "bench_seconds", "a histogram", buckets=LATENCY_BUCKETS, registry=registry
    )

    def no_op_span() -> None:
        with tracing.span("bench"):
            pass

    no_op = trace.NoOpTracer()

    def bare_no_op_span() -> None:  # the SDK's spans below are bare too
        with no_op.start_as_current_span("bench", record_exception=True):
            pass

    return [
        ("Counter.inc()", per_call_ns(counter.inc, number)),
        (
            'Counter.labels("done").inc()',
            per_call_ns(lambda: labelled.labels("done").inc(), number),
        ),
        ("Histogram.observe() (14 buckets)", per_call_ns(lambda: histogram.observe(0.003), number)),
        (
            "a span, tracing off (ling.tracing.span without a provider)",
            per_call_ns(no_op_span, number),
        ),
        ("a message's trace context, tracing off", per_call_ns(tracing.attachment, number)),
        (
            "a span of the no-op API alone (no ling.tracing.span)",
            per_call_ns(bare_no_op_span, number),
        ),
        ("(on) a span of the SDK alone, sampled out", per_span_ns(ALWAYS_OFF, number)),
        (
            "(on) a span of the SDK alone, sampled: recorded, batched",
            per_span_ns(ALWAYS_ON, number),
        ),
    ]


def sampling(spans: list[ReceivedSpan], fleet: Fleet) -> list[str]:
    """Lines on what the sink received: spans, traces, and the sampled share of the root
    operations the benchmark caused (every learner step, every Translate call)."""
    roots = [s for s in spans if s.parent_span_id is None]
    steps = sum(1 for s in roots if s.name == "learner step")
    translations = sum(1 for s in roots if s.name == TRANSLATE_SPAN)
    services = sorted({s.service for s in spans})
    return [
        f"spans received by the trace sink: {len(spans):,} in {len({s.trace_id for s in spans}):,}"
        f" traces, from {', '.join(services)}",
        f"learner steps traced: {steps} of {len(fleet.passing.commands)}"
        f" ({steps / max(1, len(fleet.passing.commands)):.1%})",
        f"Translate calls traced: {translations} of {fleet.translations}"
        f" ({translations / max(1, fleet.translations):.1%})",
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=20, help="timed rounds of each fleet")
    parser.add_argument("--steps", type=int, default=200, help="timed steps per round")
    parser.add_argument("--passes", type=int, default=20, help="passes of 5 Translate per round")
    parser.add_argument("--quick", action="store_true", help="tiny sizes: does it still run")
    parser.add_argument(
        "--sampled", type=float, default=0.1, help="share of traces sampled (default 0.1)"
    )
    parser.add_argument(
        "--metrics-only", action="store_true", help='"on" without tracing: what metrics cost'
    )
    parser.add_argument("--seed", type=int, default=0, help="the command taught, the start cells")
    parser.add_argument(
        "--model", type=Path, default=Path("var/translator/model.pt"), help="translator model"
    )
    args = parser.parse_args()
    sizes = Sizes(2, 20, 2) if args.quick else Sizes(args.rounds, args.steps, args.passes)
    episode_steps = SKIPPED + sizes.steps + 1
    rng = random.Random(args.seed)
    # First, in a process that runs nothing else yet: after the fleets, with their clients,
    # routers and the sink closed, a span without a provider measured three times slower here.
    paid = always_paid(20_000 if args.quick else 200_000)
    var = Path("bench/out/observability")
    shutil.rmtree(var, ignore_errors=True)  # a learner resumes what it finds: start empty
    with TraceSink() as sink, ExitStack() as stack:
        configurations = {
            "off": {"LING_METRICS_ADDRESS": "off"},
            "on": {"LING_METRICS_ADDRESS": "127.0.0.1:0"},
        }
        if not args.metrics_only:
            configurations["on"] |= {
                **sink.environ,
                "OTEL_TRACES_SAMPLER": "parentbased_traceidratio",
                "OTEL_TRACES_SAMPLER_ARG": str(args.sampled),
                "OTEL_BSP_SCHEDULE_DELAY": "1000",
            }
        fleets = [
            started(
                stack,
                name,
                plan_of(name, var, args.model, episode_steps, observed),
                episode_steps,
                scraped=name == "on",
            )
            for name, observed in configurations.items()
        ]
        command = rng.choice(TAUGHT)
        # Round 0 warms both fleets up (the first episode's solutions, the model's first calls).
        for number in range(sizes.rounds + 1):
            cell = rng.choice(LIVING_ROOM.cells)
            for fleet in fleets if number % 2 else fleets[::-1]:
                with fleet.measured():
                    fleet.translate(sizes.passes, timed_round=number > 0)
                    if number == 0:
                        fleet.start(command)
                    fleet.episode(cell, timed_round=number > 0)
            print(f"round {number} of {sizes.rounds} done", flush=True)
        scraper = fleets[1].scraper
        assert scraper is not None
        stack.close()  # the services stop, and export the spans still waiting
        spans = sink.spans
    off, on = fleets
    print(
        f"\n{sizes.rounds} rounds; per round and fleet an episode of {episode_steps} steps "
        f"({SKIPPED} not timed) of {command!r} and {sizes.passes * len(COMMANDS)} Translate "
        "calls\n"
    )
    print("| metric | off | on | ratio on/off |")
    print("|---|---:|---:|---:|")
    for metric, times in off.times.items():
        low, high = quantiles(times), quantiles(on.times[metric])
        for q in ("p50", "p90", "p99"):
            print(f"| {metric}, {q} ms | {low[q]:.2f} | {high[q]:.2f} | {high[q] / low[q]:.3f} |")
    print(
        f"\nSamples: {len(off.times[STEP])} / {len(on.times[STEP])} steps, "
        f"{len(off.times[TRANSLATE])} / {len(on.times[TRANSLATE])} Translate calls (off / on)."
        ' "off" still counts every '
        "metric in process (prometheus-client's counters cannot be turned off) and runs the "
        "spans without a provider; what one of those costs here (measured before the fleets "
        "started):\n"
    )
    print("| call, in this process | ns |")
    print("|---|---:|")
    for name, ns in paid:
        print(f"| {name} | {ns:.0f} |")
    print(
        f"\nscrapes of /metrics: {scraper.scrapes:,} ({scraper.failures} failed), "
        f"{scraper.bytes / max(1, scraper.scrapes) / 1024:.1f} KiB each"
    )
    for line in sampling(spans, on):
        print(line)


if __name__ == "__main__":
    main()
