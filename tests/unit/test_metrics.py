"""The fleet's metrics follow Prometheus's conventions, are all documented, and the pieces of
the library that name kinds and methods stay bounded."""

from __future__ import annotations

import importlib
import re
from pathlib import Path

import pytest
from prometheus_client import REGISTRY
from prometheus_client.metrics import MetricWrapperBase
from prometheus_client.metrics_core import Metric

from ling.bus import kind_of, metrics_key, robot_key
from ling.errors import InvalidArgument
from ling.tracing import split_method

DOCS = Path(__file__).parents[2] / "docs" / "observability.md"
#: Each service's metrics module and the prefix its names carry (the service's own name).
SERVICES = {
    "translator.metrics": "translator_",
    "knowledge.metrics": "knowledge_",
    "learner.metrics": "learner_",
    "robot_adapter.metrics": "robot_adapter_",
}
LIBRARY = ("ling_", "grpc_server_")
UNBOUNDED = {"session_id", "robot_id", "trainer", "instance_id", "command", "entry_id"}


def families() -> dict[str, Metric]:
    """Every family the fleet's processes register, by name (the services' modules loaded),
    but prometheus-client's own (``process_``, ``python_``)."""
    for module in SERVICES:
        importlib.import_module(module)
    importlib.import_module("ling.metrics")
    found = {f.name: f for f in REGISTRY.collect()}
    return {n: f for n, f in found.items() if not n.startswith(("process_", "python_"))}


def test_every_name_has_its_owners_prefix_a_unit_and_bounded_labels() -> None:
    found = families()
    assert len(found) >= 25
    for name, family in found.items():
        assert re.fullmatch(r"[a-z][a-z0-9_]*", name), name
        assert name.startswith((*LIBRARY, *SERVICES.values())), f"{name}: whose is it?"
        if family.type == "histogram":
            assert name.endswith("_seconds") or name in {
                "learner_hypotheses",
                "learner_feedback_per_learned_task",
            }, f"{name}: a histogram of time is in seconds"
    assert {n for n in found if n.startswith("learner_")} >= {
        "learner_sessions",
        "learner_steps",  # a counter's family name; its sample is learner_steps_total
        "learner_feedback",
        "learner_feedback_refused",
        "learner_checkpoint_seconds",
    }


def test_no_metric_is_labelled_by_an_unbounded_id() -> None:
    modules = [importlib.import_module(m) for m in (*SERVICES, "ling.metrics")]
    wrappers = [v for m in modules for v in vars(m).values() if isinstance(v, MetricWrapperBase)]
    assert len(wrappers) >= 18
    for wrapper in wrappers:
        labels = set(wrapper._labelnames)  # what a sample may be labelled by, used or not
        assert not labels & UNBOUNDED, f"{wrapper._name} is labelled by {labels & UNBOUNDED}"
    for name, family in families().items():  # the collectors' (sessions, model) have samples
        labels = {k for sample in family.samples for k in sample.labels}
        assert not labels & UNBOUNDED, f"{name} is labelled by {labels & UNBOUNDED}"


def test_every_metric_is_in_the_operators_docs() -> None:
    text = DOCS.read_text(encoding="utf-8")
    for name, family in families().items():
        shown = f"{name}_total" if family.type == "counter" else name
        assert f"`{shown}`" in text, f"docs/observability.md does not list {shown}"


@pytest.mark.parametrize(
    ("key", "kind"),
    [
        (robot_key("kuri-1", "action"), "action"),
        (robot_key("kuri-1", "state"), "state"),
        ("ling/v1/knowledge/changes", "changes"),
        ("ling/v1/translator/translate", "translate"),
        ("ling/v1/alive/learner/host-1", "alive"),
        (metrics_key("learner", "host-1"), "metrics"),
        ("ling/v1/robot/kuri-1/state/extra", "robot"),
        ("elsewhere/key", "other"),
    ],
)
def test_a_keys_kind_is_a_short_bounded_name(key: str, kind: str) -> None:
    assert kind_of(key) == kind


def test_a_metrics_key_is_the_twin_of_a_liveliness_token_and_refuses_a_bad_instance() -> None:
    assert metrics_key("robot-adapter", "kuri-1") == "ling/v1/metrics/robot-adapter/kuri-1"
    with pytest.raises(InvalidArgument):
        metrics_key("learner", "a/b")


def test_a_grpc_method_splits_into_its_service_and_name() -> None:
    assert split_method("/ling.learner.v1.LearnerService/StartTask") == (
        "ling.learner.v1.LearnerService",
        "StartTask",
    )
    assert split_method("Odd") == ("unknown", "Odd")
