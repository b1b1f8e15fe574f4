"""How ling_tools.pod turns deploy/compose.yaml into podman containers (no podman needed), and
the router entry point's config (ling.router)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml  # type: ignore[import-untyped]

from ling import router
from ling_tools.pod import COMPOSE, LOCAL_IMAGES, PodFleet, interpolate


def test_interpolation_is_composes() -> None:
    env = {"SET": "x", "EMPTY": ""}
    assert interpolate("${SET} ${SET:-d} ${UNSET:-d} ${EMPTY:-d} ${UNSET} $$HOME", env) == (
        "x x d d  $HOME"
    )
    assert interpolate("${EMPTY-d} ${SET:?must} ${EMPTY?must}", env) == " x "
    with pytest.raises(ValueError, match=r"UNSET must be set: see deploy/\.env"):
        interpolate("${UNSET:?see deploy/.env}", env)
    with pytest.raises(ValueError, match="EMPTY must be set"):
        interpolate("${EMPTY:?}", env)


def fleet(tmp_path: Path, **scale: int) -> PodFleet:
    return PodFleet.from_compose("f", COMPOSE, tmp_path, scale, env=LOCAL_IMAGES)


def options(fleet: PodFleet, host: str) -> list[str]:
    return list(fleet.container(host).options)


def test_images_from_a_registry_are_replaced_by_the_local_ones_when_asked(tmp_path: Path) -> None:
    local = fleet(tmp_path)
    assert local.container("zenohd").image == "localhost/ling/zenohd:dev"
    assert local.container("redis").image == "localhost/ling/redis:dev"
    default = PodFleet.from_compose("f", COMPOSE, tmp_path, env={})
    assert default.container("zenohd").image.startswith("eclipse/zenoh:")
    assert default.container("learner").image == "ling/learner:dev"


def test_every_container_shares_the_fleets_namespace_and_knows_every_host(tmp_path: Path) -> None:
    pod = fleet(tmp_path, knowledge=2)
    hosts = {c.host for c in pod.containers}
    assert {"zenohd", "redis", "learner", "knowledge", "knowledge-2", "kuri-1"} <= hosts
    for container in pod.containers:
        opts = options(pod, container.host)
        assert "--network=ns:/run/netns/f" in opts
        assert f"--hostname={container.host}" in opts and f"--name=f-{container.host}" in opts
        assert {f"--add-host={h}:127.0.0.1" for h in hosts} <= set(opts)
        assert not any(o.startswith(("--publish", "-p")) for o in opts)


def test_a_replica_listens_on_a_port_of_its_own(tmp_path: Path) -> None:
    pod = fleet(tmp_path, knowledge=2, translator=2)
    assert "--env=LING_GRPC_ADDRESS=0.0.0.0:50152" in options(pod, "knowledge-2")
    assert "--env=LING_GRPC_ADDRESS=0.0.0.0:50151" in options(pod, "translator-2")
    assert not any("LING_GRPC_ADDRESS" in o for o in options(pod, "knowledge"))
    # Their metrics ports move alike, away from the first replica's and every other one's.
    assert "--env=LING_METRICS_ADDRESS=0.0.0.0:9552" in options(pod, "knowledge-2")
    assert "--env=LING_METRICS_ADDRESS=0.0.0.0:9551" in options(pod, "translator-2")
    assert "--env=LING_METRICS_ADDRESS=0.0.0.0:9452" in options(pod, "knowledge")
    metrics = [o for c in pod.containers for o in options(pod, c.host) if "METRICS" in o]
    ports = [o.rsplit(":", 1)[1] for o in metrics]
    assert len(ports) == len(set(ports)) == 7, metrics
    assert [c.host for c in pod.of("knowledge")] == ["knowledge", "knowledge-2"]
    with pytest.raises(ValueError, match="oracle"):
        fleet(tmp_path, oracle=2)


def test_dependencies_start_first(tmp_path: Path) -> None:
    order = [c.host for c in fleet(tmp_path, knowledge=2).in_order()]
    assert order.index("zenohd") < order.index("knowledge") < order.index("translator")
    assert order.index("redis") < order.index("knowledge-2") < order.index("learner")
    assert fleet(tmp_path).container("learner").depends["translator"] == "service_healthy"


def test_volumes_health_checks_and_restarts_are_composes(tmp_path: Path) -> None:
    pod = fleet(tmp_path)
    redis = options(pod, "redis")
    assert "--volume=f_redis-data:/data" in redis
    assert "--volume=f_translator-var:/srv/ling/var" in options(pod, "translator")
    assert pod.volumes == ["f_translator-var", "f_redis-data", "f_prometheus-data"]
    assert f"--health-cmd={json.dumps(['redis-cli', 'ping'])}" in redis
    assert "--health-interval=disable" in redis and "--health-retries=12" in redis
    assert "--health-cmd=nc -z 127.0.0.1 7447" in options(pod, "zenohd")
    ca = f"--volume={tmp_path.resolve()}/var/pki/ca.crt:/etc/ling/tls/ca.crt:ro"
    assert ca in options(pod, "learner")
    assert "--init" in options(pod, "learner") and "--restart=unless-stopped" in redis
    assert pod.container("redis").command[:3] == ("redis-server", "--appendonly", "yes")


def test_prometheus_scrapes_the_hosts_of_the_pod_and_waits_for_nobody(tmp_path: Path) -> None:
    pod = fleet(tmp_path)
    prometheus = pod.container("prometheus")
    config = f"{tmp_path.resolve()}/prometheus/prometheus.yml"
    assert f"--volume={config}:/etc/prometheus/prometheus.yml:ro" in options(pod, "prometheus")
    assert "--volume=f_prometheus-data:/var/lib/prometheus/metrics2" in options(pod, "prometheus")
    assert prometheus.image == "ling/prometheus:dev" and prometheus.depends == {}
    # The image's own health check, run when asked.
    assert not any(o.startswith("--health-cmd") for o in options(pod, "prometheus"))
    # Its targets are host names the pod maps to its loopback.
    hosts = {c.host for c in pod.containers}
    targets = yaml.safe_load((COMPOSE.parent / "prometheus" / "prometheus.yml").read_text())[
        "scrape_configs"
    ]
    named = {
        t.split(":")[0] for job in targets for s in job["static_configs"] for t in s["targets"]
    }
    assert named - {"localhost"} <= hosts, named - hosts


def test_the_router_takes_zenohds_arguments(tmp_path: Path) -> None:
    config = tmp_path / "router.json5"
    config.write_text('{ mode: "peer", listen: { endpoints: ["tcp/127.0.0.1:1"] } }')
    conf = router.config(str(config), ["tcp/127.0.0.1:2"], ["tcp/127.0.0.1:3"])
    assert json.loads(conf.get_json("mode")) == "router"
    assert json.loads(conf.get_json("listen/endpoints")) == ["tcp/127.0.0.1:2"]
    assert json.loads(conf.get_json("connect/endpoints")) == ["tcp/127.0.0.1:3"]
    kept = router.config(str(config), [], [])
    assert json.loads(kept.get_json("listen/endpoints")) == ["tcp/127.0.0.1:1"]
    assert router.main(["-c", str(tmp_path / "missing.json5")]) == 2
