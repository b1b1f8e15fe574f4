"""The protobuf contracts: one package per service, generated code imports as a package, services
are complete with a request and a response of their own per RPC, every field, enum value and
method of proto/ling/<service>/v1 carries a comment, and docs/api.md says what they say."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

from ling.knowledge.v1 import knowledge_pb2
from ling.learner.v1 import learner_pb2
from ling.robot.v1 import robot_pb2
from ling.translator.v1 import translator_pb2

ROOT = Path(__file__).resolve().parents[2]
PROTOS = sorted((ROOT / "proto").glob("ling/*/v1/*.proto"))
DECLARATION = re.compile(r"^\s*(?:(?:repeated|optional)\s+)?[\w.]+\s+\w+\s*=\s*\d+;|^\s*rpc\s")


@pytest.mark.parametrize(
    ("module", "service", "methods"),
    [
        (translator_pb2, "TranslatorService", {"Translate", "Learn", "ModelInfo"}),
        (
            knowledge_pb2,
            "KnowledgeService",
            {
                "Put",
                "Get",
                "Lookup",
                "List",
                "ListTrusted",
                "Share",
                "Revoke",
                "Delete",
                "Confirm",
                "Watch",
            },
        ),
        (
            learner_pb2,
            "LearnerService",
            {"StartTask", "Feedback", "Finish", "Answer", "Replace", "GetSession", "WatchSession"},
        ),
    ],
)
def test_services_have_their_methods(module: object, service: str, methods: set[str]) -> None:
    file = module.DESCRIPTOR  # type: ignore[attr-defined]
    descriptor = file.services_by_name[service]
    assert {m.name for m in descriptor.methods} == methods
    assert file.package == f"ling.{service.removesuffix('Service').lower()}.v1"
    for method in descriptor.methods:
        assert method.input_type.name == f"{method.name}Request"
        assert method.output_type.name == f"{method.name}Response"


def test_messages_round_trip() -> None:
    state = robot_pb2.RobotState(
        robot_id="kuri-1", cell=robot_pb2.Cell(x=1, y=3), propositions=["table"], step=7
    )
    assert robot_pb2.RobotState.FromString(state.SerializeToString()) == state
    feedback = learner_pb2.FeedbackRequest(session_id="s", value=0.0)
    assert feedback.WhichOneof("feedback") == "value"  # 0 is feedback, silence is no call
    assert learner_pb2.FeedbackRequest(session_id="s").WhichOneof("feedback") is None


def test_robot_messages_have_their_own_package() -> None:
    assert robot_pb2.DESCRIPTOR.package == "ling.robot.v1"
    assert not robot_pb2.DESCRIPTOR.services_by_name  # the robot API is the bus, not gRPC


def test_closed_sets_and_spans_are_typed() -> None:
    hypothesis = learner_pb2.Hypothesis(source=learner_pb2.HYPOTHESIS_SOURCE_KNOWLEDGE)
    assert learner_pb2.HypothesisSource.Name(hypothesis.source) == "HYPOTHESIS_SOURCE_KNOWLEDGE"
    start = learner_pb2.StartTaskRequest()
    assert not start.HasField("step_pause")  # unset: the server's pause; 0 s is a value
    start.step_pause.FromMilliseconds(0)
    assert start.HasField("step_pause")


def test_the_api_reference_is_current() -> None:
    spec = importlib.util.spec_from_file_location("reference", ROOT / "proto" / "reference.py")
    assert spec is not None and spec.loader is not None
    reference = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(reference)
    page = reference.reference(
        reference.descriptor_set([p.relative_to(ROOT / "proto") for p in PROTOS])
    )
    assert "| `Translate` |" in page and "Top-k formulas for a text." in page
    assert "`HYPOTHESIS_SOURCE_KNOWLEDGE`" in page
    assert page == (ROOT / "docs" / "api.md").read_text(), "docs/api.md is out of date: make proto"


@pytest.mark.parametrize("path", PROTOS, ids=lambda p: p.parent.parent.name)
def test_every_declaration_is_commented(path: Path) -> None:
    lines = path.read_text().splitlines()
    for i, line in enumerate(lines):
        is_enum_value = re.match(r"^\s*[A-Z][A-Z0-9_]+\s*=\s*\d+;", line)
        if DECLARATION.match(line) or is_enum_value:
            assert lines[i - 1].strip().startswith("//"), f"{path.name}:{i + 1}: {line.strip()}"
