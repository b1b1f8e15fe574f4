"""The Grafana dashboard (deploy/grafana/ling-fleet.json) and Compose's Prometheus configuration
(deploy/prometheus/prometheus.yml) ask only for what the fleet exposes: every metric an
expression names is one the services register (docs/observability.md), and Prometheus
scrapes every LING service of compose.yaml at the port its LING_METRICS_ADDRESS names.
promtool checks the configuration itself in the container tier, where the image has it."""

from __future__ import annotations

import importlib
import json
import re
from pathlib import Path
from typing import Any

import yaml  # type: ignore[import-untyped]
from prometheus_client import REGISTRY

from ling_tools.pod import interpolate

ROOT = Path(__file__).resolve().parents[2]
DASHBOARD = ROOT / "deploy" / "grafana" / "ling-fleet.json"
PROMETHEUS = ROOT / "deploy" / "prometheus" / "prometheus.yml"
COMPOSE = ROOT / "deploy" / "compose.yaml"
DATASOURCE = "${DS_PROMETHEUS}"

#: What a family of each type gives as series names.
SUFFIXES = {
    "counter": ("_total", "_created"),
    "histogram": ("_bucket", "_sum", "_count", "_created"),
    "summary": ("_sum", "_count", "_created"),
}


def known() -> set[str]:
    """Every series name the fleet's processes register (the services' metrics modules loaded,
    prometheus-client's process collector with them), and Prometheus's own ``up``."""
    for module in ("translator.metrics", "knowledge.metrics", "learner.metrics"):
        importlib.import_module(module)
    importlib.import_module("robot_adapter.metrics")
    names = {"up"}
    for family in REGISTRY.collect():
        names |= {family.name + suffix for suffix in SUFFIXES.get(family.type, ("",))}
    return names


KNOWN = known()
#: Words of PromQL that are not metric names.
KEYWORDS = {"by", "without", "on", "ignoring", "group_left", "group_right", "bool", "offset"}
KEYWORDS |= {"and", "or", "unless", "inf", "nan"}
#: The LING services' Compose services by the job that scrapes them.
JOBS = {
    "translator": ["translator"],
    "knowledge": ["knowledge"],
    "learner": ["learner"],
    "robot-adapter": ["kuri-1", "kuri-2"],
}


def dashboard() -> dict[str, Any]:
    data: dict[str, Any] = json.loads(DASHBOARD.read_text())
    return data


def panels() -> list[dict[str, Any]]:
    """Every panel, rows' nested ones too."""
    found = []
    for panel in dashboard()["panels"]:
        found.append(panel)
        found.extend(panel.get("panels", []))
    return found


def metric_names(expr: str) -> set[str]:
    """The metric names a PromQL expression selects: its identifiers without label matchers,
    ranges, groupings, strings, functions and keywords."""
    bare = re.sub(r'"(?:[^"\\]|\\.)*"', "", expr)
    bare = re.sub(r"\{[^}]*\}|\[[^\]]*\]", "", bare)
    bare = re.sub(r"\b(by|without|on|ignoring|group_left|group_right)\s*\([^)]*\)", "", bare)
    bare = re.sub(r"(?<![A-Za-z0-9_:])[0-9][0-9.]*(?:[eE][-+]?[0-9]+|[smhdwy]+)?", "", bare)
    words = re.finditer(r"[A-Za-z_:][A-Za-z0-9_:]*(?![A-Za-z0-9_:]|\s*\()", bare)
    return {w[0] for w in words if w[0].lower() not in KEYWORDS}


def test_metric_names_are_read_from_promql() -> None:
    expr = (
        'histogram_quantile(0.99, sum by (le, grpc_method) (rate(a_bucket{job="x", b!="y"}[5m])))'
        " / on (job) group_left (version) ling_service_info offset 5m or vector(0) > bool 1e3"
    )
    assert metric_names(expr) == {"a_bucket", "ling_service_info"}


def test_every_panel_has_a_title_a_datasource_and_queries() -> None:
    for panel in panels():
        assert panel.get("title"), panel["id"]
        if panel["type"] == "row":
            continue
        assert panel["datasource"] == {"type": "prometheus", "uid": DATASOURCE}, panel["title"]
        targets = panel["targets"]
        assert targets and all(t["expr"].strip() for t in targets), panel["title"]
        assert all(t["datasource"] == panel["datasource"] for t in targets), panel["title"]
        refs = [t["refId"] for t in targets]
        assert len(refs) == len(set(refs)), panel["title"]
        assert {"h", "w", "x", "y"} <= set(panel["gridPos"]), panel["title"]


def test_panel_ids_are_unique() -> None:
    ids = [panel["id"] for panel in panels()]
    assert len(ids) == len(set(ids)), ids


def test_the_datasource_is_chosen_where_the_dashboard_is_opened() -> None:
    board = dashboard()
    assert 36 <= board["schemaVersion"] <= 41
    (variable,) = [v for v in board["templating"]["list"] if v["name"] == "DS_PROMETHEUS"]
    assert (variable["type"], variable["query"]) == ("datasource", "prometheus")


def test_every_query_names_metrics_of_the_spec_only() -> None:
    used: set[str] = set()
    for panel in panels():
        for target in panel.get("targets", []):
            names = metric_names(target["expr"])
            assert names, f"{panel['title']}: {target['expr']} names no metric"
            assert names <= KNOWN, f"{panel['title']}: {names - KNOWN}"
            used |= names
    rows = {panel["title"] for panel in panels() if panel["type"] == "row"}
    assert {"Fleet overview", "Latency", "Errors", "Knowledge"} <= rows
    for name in ("learner_steps_total", "grpc_server_handled_total", "knowledge_entries"):
        assert name in used, name


def test_prometheus_scrapes_every_ling_service_of_compose_where_it_serves() -> None:
    config = yaml.safe_load(PROMETHEUS.read_text())
    assert config["global"]["scrape_interval"] == "5s"
    jobs = {
        job["job_name"]: [t for s in job["static_configs"] for t in s["targets"]]
        for job in config["scrape_configs"]
    }
    assert jobs.pop("prometheus") == ["localhost:9090"]
    services = yaml.safe_load(interpolate(COMPOSE.read_text(), {}))["services"]
    wanted: dict[str, list[str]] = {}
    for job, hosts in JOBS.items():
        for host in hosts:
            address = services[host]["environment"]["LING_METRICS_ADDRESS"]
            assert address.startswith("0.0.0.0:"), f"{host} serves its metrics on {address}"
            assert services[host]["build"]["args"]["SERVICE"] == job, host
            wanted.setdefault(job, []).append(f"{host}:{address.rsplit(':', 1)[1]}")
    assert jobs == wanted
    images = {f"ling/{service}" for service in JOBS}
    ling = {n for n, s in services.items() if s.get("image", "").split(":")[0] in images}
    assert ling == {h for hosts in JOBS.values() for h in hosts}, "a LING service not scraped"


def test_compose_runs_prometheus_on_its_config_waiting_for_nobody() -> None:
    prometheus = yaml.safe_load(interpolate(COMPOSE.read_text(), {}))["services"]["prometheus"]
    assert prometheus["build"]["args"]["SERVICE"] == "prometheus"
    assert "depends_on" not in prometheus, "a service down must show as up == 0, not stop it"
    mount = f"./{PROMETHEUS.relative_to(COMPOSE.parent)}:/etc/prometheus/prometheus.yml:ro"
    assert mount in prometheus["volumes"]
    assert prometheus["ports"] == ["127.0.0.1:9090:9090"]
