"""The fleet's Prometheus in containers (deploy/prometheus/prometheus.yml, the ling/prometheus
image): it scrapes every LING service, the series of the observability spec are there once a
trainer has taught something, and every query of the Grafana dashboard
(deploy/grafana/ling-fleet.json) runs on it without error. Queried at 127.0.0.1:9090 from the
fleet's namespace, as the services reach each other."""

from __future__ import annotations

import json
import urllib.error
import urllib.parse
import urllib.request
from typing import Any

import pytest

from ling.waiting import poll
from ling_tools.demo import Trainer
from ling_tools.pod import ROOT, podman

from .conftest import Pod

pytestmark = pytest.mark.containers

PROMETHEUS = "http://127.0.0.1:9090"
DASHBOARD = ROOT / "deploy" / "grafana" / "ling-fleet.json"
#: The jobs of prometheus.yml and how many targets each has.
JOBS = {"prometheus": 1, "translator": 1, "knowledge": 1, "learner": 1, "robot-adapter": 2}
#: What Grafana puts in place of its variables when it runs a panel's query.
GRAFANA_VARIABLES = {"$__rate_interval": "1m", "$__interval": "15s", "$__range": "1h"}


def query(expr: str) -> dict[str, Any]:
    """Prometheus's answer to an instant query, an error's included (it says 400 or 422)."""
    url = f"{PROMETHEUS}/api/v1/query?{urllib.parse.urlencode({'query': expr})}"
    try:
        with urllib.request.urlopen(url, timeout=10) as answer:
            result: dict[str, Any] = json.load(answer)
    except urllib.error.HTTPError as error:
        result = json.load(error)
    return result


def series(expr: str) -> list[dict[str, Any]]:
    answer = query(expr)
    assert answer["status"] == "success", (expr, answer)
    found: list[dict[str, Any]] = answer["data"]["result"]
    return found


def targets() -> list[dict[str, Any]]:
    with urllib.request.urlopen(f"{PROMETHEUS}/api/v1/targets", timeout=10) as answer:
        active: list[dict[str, Any]] = json.load(answer)["data"]["activeTargets"]
    return active


def test_prometheus_checks_its_mounted_config(pod: Pod) -> None:
    done = podman(
        "exec", pod.name("prometheus"), "promtool", "check", "config",
        "/etc/prometheus/prometheus.yml", check=False,
    )  # fmt: skip
    assert done.returncode == 0 and "SUCCESS" in done.stdout, done.stdout + done.stderr


def test_prometheus_scrapes_every_service(pod: Pod) -> None:
    def all_up(_: float) -> bool | None:
        up = series("up")
        jobs = {job: [s for s in up if s["metric"]["job"] == job] for job in JOBS}
        counted = {job: len(found) for job, found in jobs.items()}
        ok = counted == JOBS and all(s["value"][1] == "1" for s in up)
        return True if ok else None

    if poll(all_up, 120, interval=2) is None:
        down = {t["scrapeUrl"]: t["lastError"] for t in targets() if t["health"] != "up"}
        pytest.fail(f"not every target up after 2 minutes: {down or series('up')}")


def test_the_specs_series_are_there_after_teaching(pod: Pod) -> None:
    ann = Trainer(pod.learner("ann"), "ann", seed=3, theta=0.0, step_seconds=0.2)
    taught = ann.teach("kuri-1", "go to the table", "F table", share=True, training=True)
    assert taught.learned == ["F table"], taught
    wanted = {
        "services": "count by (service) (ling_service_info) > 0",
        "learner calls": 'grpc_server_handled_total{job="learner", grpc_method="StartTask"} > 0',
        "steps": "learner_steps_total > 0",
        "translations": "translator_translate_seconds_count > 0",
        "entries": "knowledge_entries > 0",
        "actions": "robot_adapter_actions_total > 0",
    }

    def present(_: float) -> dict[str, list[dict[str, Any]]] | None:
        found = {name: series(expr) for name, expr in wanted.items()}
        return found if all(found.values()) else None

    found = poll(present, 60, interval=2)
    missing = [name for name, expr in wanted.items() if not series(expr)]
    assert found is not None, f"no series for {missing}"
    services = {s["metric"]["service"] for s in found["services"]}
    assert services == {"translator", "knowledge", "learner", "robot-adapter"}, services
    robots = {s["metric"]["instance"].split(":")[0] for s in found["actions"]}
    assert "kuri-1" in robots, robots


def test_every_dashboard_query_runs(pod: Pod) -> None:
    board = json.loads(DASHBOARD.read_text())
    panels = [p for row in board["panels"] for p in (row, *row.get("panels", []))]
    failed = {}
    for panel in panels:
        for target in panel.get("targets", []):
            expr = target["expr"]
            for variable, value in GRAFANA_VARIABLES.items():
                expr = expr.replace(variable, value)
            answer = query(expr)
            if answer["status"] != "success":
                failed[f"{panel['title']}: {expr}"] = answer.get("error")
    assert not failed, failed
