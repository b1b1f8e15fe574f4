"""The trace sink receives what the SDK's own OTLP/gRPC exporter sends, over loopback."""

from __future__ import annotations

import pytest
from opentelemetry.exporter.otlp.proto.grpc.trace_exporter import OTLPSpanExporter
from opentelemetry.sdk.resources import SERVICE_NAME, Resource
from opentelemetry.sdk.trace import TracerProvider
from opentelemetry.sdk.trace.export import SimpleSpanProcessor
from opentelemetry.trace import SpanKind, Status, StatusCode
from opentelemetry.util.types import AttributeValue

from ling_tools.trace_sink import TraceSink


def test_the_sink_receives_a_parent_and_its_child_as_exported() -> None:
    with TraceSink() as sink:
        provider = TracerProvider(
            resource=Resource.create({SERVICE_NAME: "sink-test"}), shutdown_on_exit=False
        )
        exporter = OTLPSpanExporter(endpoint=sink.endpoint, insecure=True, timeout=5)
        provider.add_span_processor(SimpleSpanProcessor(exporter))
        tracer = provider.get_tracer("test")
        attributes: dict[str, AttributeValue] = {"count": 3, "ok": True, "tags": ["a", "b"]}
        with (
            tracer.start_as_current_span("parent", kind=SpanKind.SERVER) as parent,
            tracer.start_as_current_span("child", attributes=attributes) as child,
        ):
            child.set_status(Status(StatusCode.ERROR, "it broke"))
        provider.shutdown()

        spans = {s.name: s for s in sink.wait_for(lambda got: len(got) >= 2, timeout=10)}

    context = parent.get_span_context()
    assert set(spans) == {"parent", "child"}
    assert spans["parent"].trace_id == format(context.trace_id, "032x")
    assert spans["parent"].span_id == format(context.span_id, "016x")
    assert spans["parent"].parent_span_id is None
    assert spans["parent"].kind == "SERVER"
    assert spans["child"].trace_id == spans["parent"].trace_id
    assert spans["child"].parent_span_id == spans["parent"].span_id
    assert spans["child"].kind == "INTERNAL"
    assert spans["child"].attributes == attributes
    assert (spans["child"].status, spans["child"].status_message) == ("ERROR", "it broke")
    assert {s.service for s in spans.values()} == {"sink-test"}


def test_waiting_for_spans_that_never_come_says_how_many_came() -> None:
    with TraceSink() as sink, pytest.raises(TimeoutError, match="received 0 spans"):
        sink.wait_for(lambda got: len(got) > 0, timeout=0.2)
