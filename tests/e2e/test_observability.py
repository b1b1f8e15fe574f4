"""What an operator sees of a teaching session across the fleet's processes: its traces (each
service exporting over OTLP to a real receiver, ``ling_tools.trace_sink``), its JSON log lines
leading to them, and each service's metrics read over the bus as ``ling status`` reads them."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import pytest
from prometheus_client.parser import text_string_to_metric_families

from ling.bus import PREFIX, ask, metrics_key
from ling.healthcheck import Alive
from ling.learner.v1 import learner_pb2
from ling.waiting import wait_until
from ling_tools.launcher import Launcher
from ling_tools.trace_sink import ReceivedSpan, TraceSink

from .conftest import Fleet, running_fleet

pytestmark = pytest.mark.slow
LEARNER = "ling.learner.v1.LearnerService"


@pytest.fixture(scope="module")
def sink() -> Iterator[TraceSink]:
    with TraceSink() as receiver:
        yield receiver


@pytest.fixture(scope="module")
def traced(
    sink: TraceSink, tiny_model: Path, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[Fleet]:
    """The fleet with every trace sampled and exported at once, and JSON logs."""
    environ = {
        **sink.environ,
        "OTEL_TRACES_SAMPLER": "always_on",
        "OTEL_BSP_SCHEDULE_DELAY": "200",
        "LING_LOG_FORMAT": "json",
    }
    with running_fleet(tiny_model, tmp_path_factory.mktemp("traced"), environ) as fleet:
        yield fleet


@pytest.fixture(scope="module")
def taught(traced: Fleet) -> learner_pb2.Session:
    """A session on kuri-1 that has taken a few steps."""
    request = learner_pb2.StartTaskRequest(
        robot_id="kuri-1", command="go to the kitchen island", trainer="a"
    )
    session = traced.learner("a").start_task(request, timeout=60)
    assert wait_until(lambda: traced.learner("a").get_session(session.session_id).step >= 3, 60)
    return session


def children(spans: list[ReceivedSpan], parent: ReceivedSpan) -> list[ReceivedSpan]:
    return [s for s in spans if s.parent_span_id == parent.span_id]


def child(spans: list[ReceivedSpan], parent: ReceivedSpan, name: str, service: str) -> ReceivedSpan:
    found = [s for s in children(spans, parent) if s.name == name and s.service == service]
    assert found, f"no {name} of {service} under {parent.name}: {children(spans, parent)}"
    return found[0]


def test_a_start_task_shows_its_calls_to_the_translator_and_knowledge(
    sink: TraceSink, taught: learner_pb2.Session
) -> None:
    method = f"{LEARNER}/StartTask"

    def traced_through() -> bool:
        spans = sink.spans
        return any(s.name == method and s.service == "learner" for s in spans) and any(
            s.service == "knowledge" and s.kind == "SERVER" for s in spans
        )

    assert sink.wait_for(lambda _: traced_through(), timeout=30)
    spans = sink.spans
    start = next(s for s in spans if s.name == method and s.kind == "SERVER")
    assert start.service == "learner" and start.status != "ERROR"
    calls = {s.name: s for s in children(spans, start) if s.kind == "CLIENT"}
    translate = calls["ling.translator.v1.TranslatorService/Translate"]
    lookup = calls["ling.knowledge.v1.KnowledgeService/Lookup"]
    assert child(spans, translate, translate.name, "translator").kind == "SERVER"
    assert child(spans, lookup, lookup.name, "knowledge").kind == "SERVER"
    asked = calls["query env"]  # the learner asks the robot for its environment
    assert child(spans, asked, "answer env", "robot-adapter").kind == "SERVER"
    assert {s.trace_id for s in (start, translate, lookup)} == {start.trace_id}


def test_one_teaching_step_is_one_trace_from_the_decision_to_the_result(
    sink: TraceSink, taught: learner_pb2.Session
) -> None:
    def step_traced() -> ReceivedSpan | None:
        spans = sink.spans
        for step in (s for s in spans if s.name == "learner step"):
            if any(s.name == "robot execute" for s in spans if s.trace_id == step.trace_id):
                return step
        return None

    assert sink.wait_for(lambda _: step_traced() is not None, timeout=30)
    step = step_traced()
    assert step is not None and step.parent_span_id is None and step.service == "learner"
    spans = [s for s in sink.spans if s.trace_id == step.trace_id]
    executed = child(spans, step, "robot execute", "robot-adapter")
    assert executed.kind == "CONSUMER" and len(spans) == 2  # a step is two spans, no more


def test_a_json_log_line_leads_to_its_trace(
    traced: Fleet, sink: TraceSink, taught: learner_pb2.Session
) -> None:
    lines = [json.loads(line) for line in learner_log(traced.launcher).read_text().splitlines()]
    learns = [line for line in lines if "the robot learns" in line.get("message", "")]
    assert learns, "the learner said nothing of the session it started"
    line = learns[-1]
    assert line["service"] == "learner" and line["session_id"] == taught.session_id
    start = next(
        s for s in sink.spans if s.name == f"{LEARNER}/StartTask" and s.span_id == line["span_id"]
    )
    assert start.trace_id == line["trace_id"]


def learner_log(launcher: Launcher) -> Path:
    return next(r.log for r in launcher.running if r.service.name == "learner")


def test_every_service_answers_for_its_metrics_on_the_bus(
    traced: Fleet, taught: learner_pb2.Session
) -> None:
    """Each instance heard by its liveliness token answers at the twin metrics key."""
    session = traced.launcher.session
    heard = Alive(session, f"{PREFIX}/alive/**")
    try:
        services = {"translator", "knowledge", "learner", "robot-adapter"}
        assert wait_until(lambda: services <= {t.split("/")[3] for t in heard.tokens()}, 30)
        tokens = heard.tokens()
    finally:
        heard.close()
    figures: dict[str, dict[str, float]] = {}
    for token in tokens:
        service, instance = token.split("/")[3:5]
        reply = ask(session, metrics_key(service, instance), timeout=10)
        assert reply is not None and reply.ok is not None, token
        text = reply.ok.payload.to_bytes().decode()
        found = figures.setdefault(service, {})
        for family in text_string_to_metric_families(text):
            for sample in family.samples:  # summed over labels
                found[sample.name] = found.get(sample.name, 0.0) + sample.value
    assert set(figures) == services
    for service, summed in figures.items():
        assert summed["ling_service_info"] >= 1, service
        assert summed["process_start_time_seconds"] > 0, service
    assert figures["learner"]["learner_steps_total"] >= 3
    assert figures["translator"]["translator_translate_seconds_count"] >= 1
    assert figures["robot-adapter"]["robot_adapter_actions_total"] >= 1
    assert "knowledge_entries" in figures["knowledge"]
