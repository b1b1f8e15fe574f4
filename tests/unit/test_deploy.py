"""The deployment files agree with the services they start (deploy/, docs/deploy.md).

Settings: every environment variable that deploy/compose.yaml, the Kubernetes base or the image
sets for a service is one that service reads: a variable of its settings model
(``ling.settings.variables``, the bus's ``LING_ZENOH_*`` included). Images: one Dockerfile, a
stage per image (the four services, zenohd, Redis), each built on earlier stages or a base image
that a build argument names; service images non-root, with a health check, listening where their
LING_GRPC_ADDRESS says; the translator's model baked in outside every volume; the router and
Redis images started and checked as Compose and Kubernetes start and check theirs. Compose
(read after ``${VAR:-default}`` is filled in) and Kubernetes: ports, probes and addresses agree
with the images; file lists are complete. Security: the router's config is ling.security.acl's
output (``make docs``); every container joins the bus over TLS and serves and calls gRPC over
mutual TLS with its own certificate, key and the fleet's CA (gRPC services: the token key too),
mounted read-only and nothing else of the PKI; health checks show the container's own identity,
and none is a plaintext native gRPC probe. Metrics: every LING container serves /metrics at
LING_METRICS_ADDRESS on the spec's port, distinct for each, unpublished; Kubernetes pods declare
it and are annotated for Prometheus, which discovers them with a Role that only lists pods and
runs on the paths of the ling/prometheus image. The rendered base (``kubectl kustomize``): each
object matches its kind's schema, and every name it refers to exists."""

from __future__ import annotations

import copy
import json
import re
import shlex
import shutil
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from importlib.metadata import version
from pathlib import Path, PurePosixPath
from typing import Any

import pytest
import yaml  # type: ignore[import-untyped]

from knowledge.config import KnowledgeSettings
from learner import metrics as learner_metrics
from learner.config import LearnerSettings
from learner.session import Status
from ling import router
from ling.healthcheck import ProbeSettings
from ling.security import acl, pki
from ling.settings import Settings, variables
from ling_tools.manifests import PROBES, Doc, named, reference_problems, render, schema_problems
from ling_tools.pod import LOCAL_IMAGES, interpolate
from robot_adapter.config import RobotAdapterSettings
from translator.config import TranslatorSettings

ROOT = Path(__file__).resolve().parents[2]
DEPLOY = ROOT / "deploy"
DOCKERFILE = DEPLOY / "docker" / "Dockerfile"
COMPOSE = DEPLOY / "compose.yaml"
K8S = DEPLOY / "k8s" / "base"
ROUTER = DEPLOY / "zenoh" / "router.json5"
MAKEFILE = ROOT / "Makefile"

PACKAGES = {
    "translator": "translator",
    "learner": "learner",
    "knowledge": "knowledge",
    "robot-adapter": "robot_adapter",
}
SETTINGS: dict[str, type[Settings]] = {
    "translator": TranslatorSettings,
    "learner": LearnerSettings,
    "knowledge": KnowledgeSettings,
    "robot-adapter": RobotAdapterSettings,
}
GRPC = ("translator", "knowledge", "learner")
#: Every image the Dockerfile builds, a stage each: the services, the router, Redis, Prometheus.
IMAGES = (*PACKAGES, "zenohd", "redis", "prometheus")
BUS_CONNECT = "tls/zenohd:7447"
ROUTER_HOST = "zenohd"
MESH_SERVICE = "zenohd-mesh"  # Kubernetes' routers by name: <pod>.zenohd-mesh
#: The settings that point a process at its own credentials.
TLS = ("LING_TLS_CA", "LING_TLS_CERT", "LING_TLS_KEY")
TOKEN = "LING_TOKEN_PUBLIC_KEY"
#: The health check's setting that an image sets besides the service's own.
PROBE = "LING_PROBE_IDENTITY"
#: Where each service serves Prometheus's /metrics in a container (the observability spec):
#: distinct, since under ling_tools.pod they share one loopback; a robot by its id.
METRICS_PORTS = {"translator": 9451, "knowledge": 9452, "learner": 9453}
ROBOT_METRICS_PORTS = {"kuri-1": 9461, "kuri-2": 9462}
METRICS = "LING_METRICS_ADDRESS"
#: Settings that name where a process listens, not a service it calls.
# Addresses of the process itself (where it listens, where others reach it), not of a peer.
LISTENING = ("LING_GRPC_ADDRESS", METRICS, "LING_LEARNER_ADVERTISED_ADDRESS")


# --- what the services read -------------------------------------------------------------------


def service_settings(service: str) -> dict[str, str]:
    """The variables of a service's settings model and their defaults."""
    return {v.name: v.default for v in variables(SETTINGS[service])}


def documented(service: str) -> set[str]:
    return set(service_settings(service))


EXPANDED = re.compile(r"\$\(([A-Za-z_][A-Za-z0-9_]*)\)")


def port_of(address: str) -> int:
    return int(address.rsplit(":", 1)[1])


def identity(service: str, env: dict[str, Any]) -> str:
    """The certificate name a container of ``service`` runs as."""
    return pki.robot_identity(env["LING_ROBOT_ID"]) if service == "robot-adapter" else service


def credential_files(service: str) -> set[str]:
    """What a container of ``service`` reads of the PKI: TLS's three files, gRPC's token key."""
    return {*TLS, TOKEN} if service in GRPC else set(TLS)


# --- the Dockerfile ---------------------------------------------------------------------------


@dataclass
class Stage:
    name: str
    base: str
    instructions: list[tuple[str, str]] = field(default_factory=list)


def dockerfile_lines() -> list[str]:
    """The Dockerfile's instructions, continuation lines joined, comments left out."""
    logical: list[str] = []
    pending = ""
    for raw in DOCKERFILE.read_text().splitlines():
        line = raw.strip()
        if line.startswith("#") or not line:
            continue
        if line.endswith("\\"):
            pending += line[:-1] + " "
            continue
        logical.append(pending + line)
        pending = ""
    return logical


def global_args() -> dict[str, str]:
    """The ARGs before the first FROM (those a FROM may use): name -> default ('' if none)."""
    found: dict[str, str] = {}
    for line in dockerfile_lines():
        keyword, _, rest = line.partition(" ")
        if keyword.upper() == "FROM":
            break
        if keyword.upper() == "ARG":
            name, _, default = rest.strip().partition("=")
            found[name] = default
    return found


def dockerfile_stages() -> tuple[dict[str, Stage], list[str]]:
    """The named stages, in order, and every FROM's base in order."""
    stages: dict[str, Stage] = {}
    bases: list[str] = []
    current: Stage | None = None
    for line in dockerfile_lines():
        keyword, _, rest = line.partition(" ")
        keyword = keyword.upper()
        if keyword == "FROM":
            words = rest.split()
            bases.append(words[0])
            current = Stage(words[2] if len(words) == 3 else "", words[0])
            if current.name:
                stages[current.name] = current
        elif current is not None:
            current.instructions.append((keyword, rest.strip()))
    return stages, bases


@dataclass
class Image:
    env: dict[str, str] = field(default_factory=dict)
    args: dict[str, str] = field(default_factory=dict)
    expose: list[int] = field(default_factory=list)
    user: str | None = None
    healthcheck: str | None = None
    entrypoint: list[str] | None = None
    cmd: list[str] | None = None
    workdir: str | None = None
    volumes: list[str] = field(default_factory=list)
    #: Each COPY's words, its build arguments' defaults filled in.
    copies: list[list[str]] = field(default_factory=list)


def image(service: str) -> Image:
    """What the image of a service ends up with, its stage's ancestors included."""
    stages, _ = dockerfile_stages()
    assert service in stages, f"deploy/docker/Dockerfile has no stage {service!r}"
    chain: list[Stage] = []
    name = service
    while name in stages:
        chain.insert(0, stages[name])
        name = stages[name].base
    result = Image()
    for stage in chain:
        for keyword, rest in stage.instructions:
            if keyword == "ENV":
                for word in shlex.split(rest):
                    name, _, value = word.partition("=")
                    result.env[name] = value
            elif keyword == "ARG":
                name, _, value = rest.partition("=")
                result.args[name] = value
            elif keyword == "EXPOSE":
                result.expose += [int(p.split("/")[0]) for p in rest.split()]
            elif keyword == "USER":
                result.user = rest
            elif keyword == "HEALTHCHECK":
                result.healthcheck = rest
            elif keyword == "ENTRYPOINT":
                result.entrypoint = json.loads(rest)
            elif keyword == "CMD":
                result.cmd = json.loads(rest)
            elif keyword == "WORKDIR":
                result.workdir = rest
            elif keyword == "VOLUME":
                result.volumes += json.loads(rest) if rest.startswith("[") else rest.split()
            elif keyword == "COPY":
                result.copies.append(shlex.split(interpolate(rest, result.args)))
    return result


@dataclass(frozen=True)
class HealthCheck:
    options: dict[str, str]
    argv: list[str]


def health_check(built: Image) -> HealthCheck:
    """An image's HEALTHCHECK: its options (interval=15s, ...) and its command's words."""
    assert built.healthcheck is not None, "the image has no HEALTHCHECK"
    head, _, command = built.healthcheck.partition("CMD ")
    options = dict(word.removeprefix("--").split("=", 1) for word in head.split())
    argv = json.loads(command) if command.startswith("[") else shlex.split(command)
    return HealthCheck(options, argv)


def seconds(duration: str) -> float:
    """A Docker duration (90s, 2m, 1h30m) in seconds."""
    parts = re.findall(r"([0-9.]+)(ms|s|m|h)", duration)
    assert parts and "".join(n + u for n, u in parts) == duration, f"not a duration: {duration}"
    unit = {"ms": 0.001, "s": 1, "m": 60, "h": 3600}
    return sum(float(number) * unit[suffix] for number, suffix in parts)


def assert_non_root(user: str | None, numeric: bool = True) -> None:
    assert user is not None, "no USER: the image would run as root"
    uid = user.split(":")[0]
    assert uid not in ("0", "root"), f"USER {user} is root"
    # Kubernetes' runAsNonRoot can check a numeric user only.
    assert uid.isdigit() or not numeric, f"USER {user} is not numeric"


def grpc_address(service: str, env: dict[str, Any]) -> str:
    """LING_GRPC_ADDRESS as set for a container, else as its image sets it."""
    return str(env.get("LING_GRPC_ADDRESS", image(service).env["LING_GRPC_ADDRESS"]))


def test_one_dockerfile_a_stage_per_image() -> None:
    stages, bases = dockerfile_stages()
    assert bases[-1] == "${SERVICE}", "the last stage must be FROM ${SERVICE}"
    assert "SERVICE" in global_args(), "FROM ${SERVICE} needs a global ARG SERVICE"
    assert set(IMAGES) <= set(stages), set(IMAGES) - set(stages)
    assert bases.count("${SERVICE}") == 1 and len(bases) == len(stages) + 1, "an unnamed stage"
    earlier: set[str] = set()
    for name, stage in stages.items():
        if stage.base in stages:
            assert stage.base in earlier, f"{name} builds on {stage.base}, a later stage"
        else:  # an image of a registry only through a build argument (make images sets them)
            arg = stage.base.removeprefix("${").removesuffix("}")
            assert global_args().get(arg), f"{name} is FROM {stage.base}, no global ARG default"
        for keyword, rest in stage.instructions:
            source = re.search(r"--from=(\S+)", rest) if keyword == "COPY" else None
            assert source is None or source[1] in earlier, f"{name} copies from {source}"
        earlier.add(name)


@pytest.mark.parametrize("service", PACKAGES)
def test_image_runs_the_service_as_non_root_with_a_health_check(service: str) -> None:
    built = image(service)
    assert built.entrypoint == ["python", "-m", PACKAGES[service]]
    assert_non_root(built.user)
    assert built.healthcheck is not None and "python -m ling.healthcheck" in built.healthcheck
    if service in GRPC:
        assert "ling.healthcheck grpc" in built.healthcheck
        assert "${LING_GRPC_ADDRESS##*:}" in built.healthcheck
        assert built.env[PROBE] == service, "the check must show the service's own certificate"
    else:
        assert 'alive "robot-adapter/${LING_ROBOT_ID' in built.healthcheck
        assert f'{PROBE}="robot-adapter/${{LING_ROBOT_ID' in built.healthcheck


def metrics_port(service: str, env: Mapping[str, Any]) -> int:
    """The spec's metrics port of a container of ``service``."""
    if service == "robot-adapter":
        return ROBOT_METRICS_PORTS[env["LING_ROBOT_ID"]]
    return METRICS_PORTS[service]


@pytest.mark.parametrize("service", PACKAGES)
def test_image_listens_where_it_says(service: str) -> None:
    built = image(service)
    metrics = built.env[METRICS]
    assert metrics.startswith("0.0.0.0:"), "Prometheus scrapes from outside the container"
    assert port_of(metrics) == metrics_port(service, {"LING_ROBOT_ID": "kuri-1"})
    if service not in GRPC:
        assert built.expose == [port_of(metrics)] and "LING_GRPC_ADDRESS" not in built.env
        return
    address = built.env["LING_GRPC_ADDRESS"]
    assert address.startswith("0.0.0.0:"), "in a container gRPC must listen on every interface"
    assert built.expose == [port_of(address), port_of(metrics)]
    default = service_settings(service)["LING_GRPC_ADDRESS"]
    assert port_of(default) == port_of(address), f"the image moved {service} off {default}"


@pytest.mark.parametrize("service", PACKAGES)
def test_image_sets_documented_settings_only(service: str) -> None:
    names = {n for n in image(service).env if n.startswith("LING_")}
    # The health check (ProbeSettings) runs in the image too: the identity it shows.
    allowed = documented(service) | {PROBE}
    assert PROBE in {v.name for v in variables(ProbeSettings)}
    assert names <= allowed, names - allowed


def is_under(path: str, folder: str) -> bool:
    return PurePosixPath(path).is_relative_to(folder)


def test_translator_image_has_its_model_baked_in_outside_every_volume() -> None:
    built = image("translator")
    checkpoint = built.env["LING_TRANSLATOR_CHECKPOINT"]
    assert PurePosixPath(checkpoint).is_absolute(), "the image's model must not depend on WORKDIR"
    sources = {words[-1]: words[:-1] for words in built.copies}
    # The build context's file that `make model` writes, the translator's default checkpoint.
    made = service_settings("translator")["LING_TRANSLATOR_CHECKPOINT"]
    assert sources.get(checkpoint) == [made], f"the image copies no model to {checkpoint}"
    assert f"--out {made}" in MAKEFILE.read_text(), "make model writes the model elsewhere"
    hiding = [v for v in built.volumes if is_under(checkpoint, v)]
    hiding += [t for s in compose_services_of("translator").values() for t in compose_targets(s)]
    hiding += [
        m["mountPath"] for s, _, c in workloads() if s == "translator" for m in c["volumeMounts"]
    ]
    assert not [v for v in hiding if is_under(checkpoint, v)], f"a volume hides {checkpoint}"
    # A baked model loads in seconds: the image does not wait minutes for training.
    assert seconds(health_check(built).options["start-period"]) <= 300


def test_what_the_translator_learns_is_saved_in_a_volume_everywhere() -> None:
    """Its versions (``LING_TRANSLATOR_MODELS``, relative to WORKDIR) outlive the container:
    a volume in the image, a named volume in Compose, the emptyDir in Kubernetes."""
    built = image("translator")
    assert built.workdir is not None
    learned = PurePosixPath(
        built.env.get("LING_TRANSLATOR_MODELS")
        or f"{built.workdir}/{service_settings('translator')['LING_TRANSLATOR_MODELS']}"
    )
    assert any(learned.is_relative_to(v) for v in built.volumes)
    (translator,) = compose_services_of("translator").values()
    assert any(learned.is_relative_to(t) for t in compose_targets(translator))
    mounts = [
        m["mountPath"] for s, _, c in workloads() if s == "translator" for m in c["volumeMounts"]
    ]
    assert any(learned.is_relative_to(m) for m in mounts)


def test_router_image_starts_and_is_checked_as_eclipse_zenoh() -> None:
    built = image(ROUTER_HOST)
    assert built.entrypoint == ["python", "-m", "ling.router"]
    assert_non_root(built.user)
    assert built.expose == [port_of(BUS_CONNECT)]
    check = health_check(built)
    assert check.argv == ["nc", "-z", "127.0.0.1", str(port_of(BUS_CONNECT))]
    zenohd = compose()["services"][ROUTER_HOST]
    assert compose_check(zenohd) == check.argv, "Compose checks either router image alike"
    # Compose's and Kubernetes' arguments, written for zenohd, are ling.router's too.
    (k8s,) = [c for d in manifests() if d["metadata"]["name"] == ROUTER_HOST for c in containers(d)]
    for command in (zenohd["command"], k8s["args"]):
        assert router._parser().parse_args(command).config == command[-1]


def test_redis_image_runs_as_compose_and_kubernetes_run_redis() -> None:
    built = image("redis")
    # uid 999, the official image's: the one the Kubernetes base runs Redis as.
    assert_non_root(built.user)
    redis = compose()["services"]["redis"]
    check = health_check(built)
    assert check.argv == ["redis-cli", "ping"] == compose_check(redis)
    assert built.workdir in built.volumes, "Redis writes its AOF to WORKDIR: a volume"
    assert compose_targets(redis) == [built.workdir], "Compose keeps no volume at /data"
    assert built.cmd is not None and redis["command"][0] == built.cmd[0] == "redis-server"
    (k8s,) = [c for d in manifests() if d["metadata"]["name"] == "redis" for c in containers(d)]
    assert [p["containerPort"] for p in k8s["ports"]] == built.expose == [6379]
    assert k8s["readinessProbe"]["exec"]["command"] == check.argv
    assert k8s["args"][0] == "redis-server"
    (pod,) = [
        d["spec"]["template"]["spec"]
        for d in manifests()
        if d["kind"] == "StatefulSet" and d["metadata"]["name"] == "redis"
    ]
    assert str(pod["securityContext"]["runAsUser"]) == (built.user or "").split(":")[0] == "999"


# --- Compose ----------------------------------------------------------------------------------


def compose(env: Mapping[str, str] | None = None) -> dict[str, Any]:
    """compose.yaml as Compose reads it: ``${VAR:-default}`` filled in from ``env`` (else the
    defaults)."""
    data: dict[str, Any] = yaml.safe_load(interpolate(COMPOSE.read_text(), env or {}))
    return data


def compose_targets(spec: dict[str, Any]) -> list[str]:
    """Where a Compose service's volumes (bind mounts and named volumes) are in the container."""
    return [volume.split(":")[1] for volume in spec.get("volumes", [])]


def compose_check(spec: dict[str, Any]) -> list[str]:
    """The words of a Compose health check's command."""
    test = spec["healthcheck"]["test"]
    if isinstance(test, str) or test[0] == "CMD-SHELL":
        return shlex.split(test if isinstance(test, str) else test[1])
    assert test[0] == "CMD", test
    return list(test[1:])


def compose_services_of(service: str) -> dict[str, dict[str, Any]]:
    """The Compose services that run the image of a LING service."""
    found = {
        name: spec
        for name, spec in compose()["services"].items()
        if spec.get("image", "").split(":")[0] == f"ling/{service}"
    }
    assert found, f"compose.yaml runs no ling/{service}"
    for spec in found.values():
        assert spec["build"]["args"]["SERVICE"] == service
        context = (DEPLOY / spec["build"]["context"]).resolve()
        assert context == ROOT and context / spec["build"]["dockerfile"] == DOCKERFILE
    return found


def compose_env(spec: dict[str, Any]) -> dict[str, str]:
    env = spec.get("environment", {})
    if isinstance(env, list):
        env = dict(item.split("=", 1) for item in env)
    return {k: str(v) for k, v in env.items()}


@pytest.mark.parametrize("service", PACKAGES)
def test_compose_sets_documented_settings_only(service: str) -> None:
    for name, spec in compose_services_of(service).items():
        extra = set(compose_env(spec)) - documented(service)
        assert not extra, f"compose service {name} sets {extra}, which {service} does not read"


def test_compose_dependencies_exist_and_can_become_healthy() -> None:
    services = compose()["services"]
    for name, spec in services.items():
        depends = spec.get("depends_on", {})
        for target in depends:
            assert target in services, f"{name} depends on {target}, which is not a service"
            if isinstance(depends, dict) and depends[target]["condition"] == "service_healthy":
                target_spec = services[target]
                service = target_spec.get("build", {}).get("args", {}).get("SERVICE")
                has_check = "healthcheck" in target_spec or (
                    service is not None and image(service).healthcheck is not None
                )
                assert has_check, f"{name} waits for {target} to be healthy; it has no check"


@pytest.mark.parametrize("service", GRPC)
def test_compose_ports_are_the_grpc_ports(service: str) -> None:
    for name, spec in compose_services_of(service).items():
        address = grpc_address(service, compose_env(spec))
        published = [int(str(p).split(":")[-1].split("/")[0]) for p in spec.get("ports", [])]
        published += [int(str(p).split("/")[0]) for p in spec.get("expose", [])]
        assert published and set(published) == {port_of(address)}, name


def test_compose_addresses_name_services_and_their_ports() -> None:
    services = compose()["services"]
    for name, spec in services.items():
        for setting, value in compose_env(spec).items():
            if setting.endswith("_ADDRESS") and setting not in LISTENING:
                host, port = value.rsplit(":", 1)
                assert host in services, f"{name}: {setting}={value} names no service"
                target = services[host]["build"]["args"]["SERVICE"]
                assert int(port) == port_of(image(target).env["LING_GRPC_ADDRESS"]), setting


def test_compose_metrics_ports_are_the_specs_and_unpublished() -> None:
    seen = []
    for service in PACKAGES:
        for name, spec in compose_services_of(service).items():
            env = compose_env(spec)
            assert env[METRICS] == f"0.0.0.0:{metrics_port(service, env)}", name
            published = [str(p) for p in spec.get("ports", [])]
            assert not [p for p in published if port_of(p) == port_of(env[METRICS])], name
            seen.append(port_of(env[METRICS]))
    assert len(seen) == len(set(seen)) == 5, seen


def test_prometheus_image_is_debians_run_as_compose_and_kubernetes_run_it() -> None:
    built = image("prometheus")
    assert_non_root(built.user)
    check = health_check(built)
    assert check.argv[:2] == ["promtool", "query"] and "http://127.0.0.1:9090" in check.argv
    assert built.expose == [9090] and built.entrypoint == ["/usr/bin/prometheus"]
    (storage,) = built.volumes
    prometheus = compose()["services"]["prometheus"]
    assert prometheus["build"]["args"]["SERVICE"] == "prometheus"
    targets = compose_targets(prometheus)
    assert "/etc/prometheus/prometheus.yml" in targets and storage in targets
    # Kubernetes runs upstream's image (Debian's has no Kubernetes discovery) on this one's
    # paths, port and user.
    (doc,) = [
        d
        for d in manifests()
        if d["kind"] == "StatefulSet" and d["metadata"]["name"] == "prometheus"
    ]
    (container,) = containers(doc)
    assert container["image"].split(":")[0] == "prom/prometheus"
    args = dict(a.removeprefix("--").split("=", 1) for a in container["args"])
    assert args["storage.tsdb.path"] == storage
    assert port_of(args["web.listen-address"]) == 9090 == container["ports"][0]["containerPort"]
    mounts = {m["mountPath"]: m for m in container["volumeMounts"]}
    assert str(Path(args["config.file"]).parent) in mounts and storage in mounts
    pod = doc["spec"]["template"]["spec"]
    assert str(pod["securityContext"]["runAsUser"]) == (built.user or "").split(":")[0]


def test_compose_bus_and_robots() -> None:
    services = compose()["services"]
    robots = []
    for service in PACKAGES:
        for name, spec in compose_services_of(service).items():
            env = compose_env(spec)
            assert env["LING_ZENOH_MODE"] == "client", name
            assert env["LING_ZENOH_CONNECT"] == BUS_CONNECT, name
            if service == "robot-adapter":
                robots.append(env["LING_ROBOT_ID"])
    assert sorted(robots) == ["kuri-1", "kuri-2"]
    zenohd = services["zenohd"]
    mount = next(v for v in zenohd["volumes"] if v.startswith("./zenoh/"))
    source, target = mount.split(":")[:2]
    assert (DEPLOY / source).resolve() == ROUTER and zenohd["command"] == ["-c", target]
    assert ROUTER_HOST in services
    redis = services["redis"]["command"]
    assert "--appendonly" in redis and redis[redis.index("--appendonly") + 1] == "yes"


#: The images Compose pulls where a registry is reachable: the variable that replaces each.
REGISTRY_IMAGES = {ROUTER_HOST: "LING_ZENOH_IMAGE", "redis": "LING_REDIS_IMAGE"}


@pytest.mark.parametrize("service", REGISTRY_IMAGES)
def test_compose_pulls_the_router_and_redis_or_runs_the_ones_make_images_builds(
    service: str,
) -> None:
    variable = REGISTRY_IMAGES[service]
    default = compose()["services"][service]["image"]
    written = yaml.safe_load(COMPOSE.read_text())["services"][service]["image"]
    assert written == f"${{{variable}:-{default}}}", f"{service}: {written}"
    local = LOCAL_IMAGES[variable]
    assert compose({variable: local})["services"][service]["image"] == local
    assert local.removeprefix("localhost/").split(":")[0] == f"ling/{service}", local
    assert service in dockerfile_stages()[0], f"the Dockerfile builds no {local}"
    (k8s,) = [c for d in manifests() if d["metadata"]["name"] == service for c in containers(d)]
    assert k8s["image"] == default, "Kubernetes runs the registry's image, as Compose does"
    if service == ROUTER_HOST:  # the router of the sessions' Zenoh release
        release = default.rsplit(":", 1)[1].split(".")[:2]
        assert release == version("eclipse-zenoh").split(".")[:2], default


def make_variable(variable: str) -> list[str]:
    """The words the Makefile sets ``variable`` to."""
    for line in MAKEFILE.read_text().splitlines():
        name, _, value = line.partition(":=")
        if name.strip() == variable:
            return shlex.split(value)
    raise AssertionError(f"the Makefile sets no {variable}")


def router_args() -> list[str]:
    """The arguments of ling.security.acl that `make docs` writes the router's config with."""
    return make_variable("ROUTER_ARGS")


def mesh_endpoint(router: str) -> str:
    """Where a router of Kubernetes' mesh is dialled, by its pod's name."""
    return f"tls/{router}.{MESH_SERVICE}:{port_of(BUS_CONNECT)}"


def test_router_configs_are_the_generators(capsys: pytest.CaptureFixture[str]) -> None:
    assert acl.main(router_args()) == 0
    assert ROUTER.read_text() == capsys.readouterr().out, f"{ROUTER} is stale: make docs"
    mesh = make_variable("ROUTER_MESH")
    for pod in mesh:
        peers = ",".join(mesh_endpoint(peer) for peer in mesh if peer != pod)
        assert acl.main([*router_args(), "--mesh", peers]) == 0
        path = K8S / f"{pod}.json5"
        assert path.read_text() == capsys.readouterr().out, f"{path} is stale: make docs"


def test_k8s_routers_are_a_mesh_that_every_service_knows() -> None:
    mesh = make_variable("ROUTER_MESH")
    (routers,) = [
        d
        for d in manifests()
        if d["kind"] == "StatefulSet" and d["metadata"]["name"] == ROUTER_HOST
    ]
    assert [f"{ROUTER_HOST}-{n}" for n in range(routers["spec"]["replicas"])] == mesh
    assert routers["spec"]["serviceName"] == MESH_SERVICE
    (generator,) = [
        g for g in kustomization()["configMapGenerator"] if g["name"] == "zenohd-config"
    ]
    assert generator["files"] == [f"{pod}.json5" for pod in mesh]
    (container,) = containers(routers)
    assert container["args"][-1].endswith("/$(POD_NAME).json5"), "each router its own config"
    pod_name = {"name": "POD_NAME", "valueFrom": {"fieldRef": {"fieldPath": "metadata.name"}}}
    assert pod_name in container["env"]
    for pod in mesh:  # one has the others, never itself: Zenoh refuses a link to itself
        config = json.loads((K8S / f"{pod}.json5").read_text())
        others = [mesh_endpoint(peer) for peer in mesh if peer != pod]
        assert config["connect"]["endpoints"] == others
    names = certificates()[certificate_of(pki.ROUTER)]["dnsNames"]
    assert {f"{pod}.{MESH_SERVICE}" for pod in mesh} <= set(names), "routers dial by name"
    connect = config_maps()["ling-bus"]["LING_ZENOH_CONNECT"].split(",")
    assert connect == [BUS_CONNECT, *(mesh_endpoint(pod) for pod in mesh)]


def router_files() -> dict[str, str]:
    """The router's CA, certificate and key as its config names them: file name -> path."""
    tls = json.loads(ROUTER.read_text())["transport"]["link"]["tls"]
    paths = {tls[k] for k in ("root_ca_certificate", "listen_certificate", "listen_private_key")}
    return {Path(path).name: path for path in paths}


def test_router_serves_tls_where_services_connect_for_the_roster() -> None:
    config = json.loads(ROUTER.read_text())
    assert config["mode"] == "router"
    assert config["transport"]["link"]["protocols"] == ["tls"]
    assert config["listen"]["endpoints"] == [f"tls/0.0.0.0:{port_of(BUS_CONNECT)}"]
    assert config["scouting"]["multicast"]["enabled"] is False
    assert set(router_files()) == {"ca.crt", "router.crt", "router.key"}
    control = config["access_control"]
    assert control["enabled"] is True and control["default_permission"] == "deny"
    names = {s["id"] for s in control["subjects"]}
    robots = [identity("robot-adapter", {"LING_ROBOT_ID": r}) for r in ("kuri-1", "kuri-2")]
    assert {*GRPC, *robots} <= names


def test_no_plain_tcp_bus_anywhere() -> None:
    for path in [COMPOSE, ROUTER, DOCKERFILE, *K8S.iterdir()]:
        assert "tcp/" not in path.read_text(), f"{path} names a plain-TCP Zenoh endpoint"


COMPOSE_PKI = "./var/pki"


def compose_mounts(spec: dict[str, Any]) -> dict[str, str]:
    """Container path -> host path of a Compose service's bind mounts; each is read-only."""
    mounts = {}
    for volume in spec.get("volumes", []):
        source, target, *mode = volume.split(":")
        if source.startswith("."):
            assert mode == ["ro"], f"{volume} must be mounted read-only"
            mounts[target] = source
    return mounts


def test_compose_router_mounts_its_own_files_where_its_config_says() -> None:
    mounts = compose_mounts(compose()["services"][ROUTER_HOST])
    for name, path in router_files().items():
        assert mounts.get(path) == f"{COMPOSE_PKI}/{name}", path
    pki_sources = {s for s in mounts.values() if s.startswith(COMPOSE_PKI)}
    assert len(pki_sources) == 3, "the router mounts more of the PKI than its own files"


@pytest.mark.parametrize("service", PACKAGES)
def test_compose_mounts_each_container_its_own_credentials_only(service: str) -> None:
    for name, spec in compose_services_of(service).items():
        env = compose_env(spec)
        mounts = compose_mounts(spec)
        own = pki.credentials(Path(COMPOSE_PKI), identity(service, env))
        wanted = {"LING_TLS_CA": own.ca, "LING_TLS_CERT": own.cert, "LING_TLS_KEY": own.key}
        if service in GRPC:
            wanted[TOKEN] = Path(COMPOSE_PKI) / "token.pub"
        assert set(wanted) == credential_files(service) <= set(env), name
        for setting, source in wanted.items():
            assert mounts.get(env[setting]) == f"./{source}", f"{name}: {setting}"
        pki_sources = {s for s in mounts.values() if s.startswith(COMPOSE_PKI)}
        assert pki_sources == {f"./{p}" for p in wanted.values()}, f"{name} mounts others' files"


# --- Kubernetes -------------------------------------------------------------------------------


def kustomization() -> dict[str, Any]:
    data: dict[str, Any] = yaml.safe_load((K8S / "kustomization.yaml").read_text())
    return data


def manifests() -> Iterator[dict[str, Any]]:
    for resource in kustomization()["resources"]:
        yield from (d for d in yaml.safe_load_all((K8S / resource).read_text()) if d)


def config_maps() -> dict[str, dict[str, str]]:
    maps: dict[str, dict[str, str]] = {}
    for generator in kustomization().get("configMapGenerator", []):
        literals = generator.get("literals", [])
        maps[generator["name"]] = dict(item.split("=", 1) for item in literals)
    for doc in manifests():
        if doc["kind"] == "ConfigMap":
            maps[doc["metadata"]["name"]] = doc.get("data", {})
    return maps


def containers(doc: dict[str, Any]) -> list[dict[str, Any]]:
    """A workload's containers; none for other kinds."""
    pod = doc.get("spec", {}).get("template", {}).get("spec", {})
    found: list[dict[str, Any]] = pod.get("containers", [])
    return found


def workloads() -> Iterator[tuple[str, dict[str, Any], dict[str, Any]]]:
    """(LING service, workload, its container) for every workload that runs a LING image."""
    for doc in manifests():
        if doc["kind"] not in ("Deployment", "StatefulSet"):
            continue
        for container in containers(doc):
            repository = container["image"].split(":")[0]
            if repository.startswith("ling/"):
                yield repository.removeprefix("ling/"), doc, container


def container_env(container: dict[str, Any]) -> dict[str, Any]:
    """Name -> value (or the valueFrom mapping), ConfigMaps of envFrom included."""
    maps = config_maps()
    env: dict[str, Any] = {}
    for source in container.get("envFrom", []):
        name = source["configMapRef"]["name"]
        assert name in maps, f"envFrom names the unknown ConfigMap {name}"
        env.update(maps[name])
    for item in container.get("env", []):
        env[item["name"]] = item.get("value", item.get("valueFrom"))
    return env


def test_kustomization_lists_exactly_the_manifests() -> None:
    listed = kustomization()["resources"]
    for resource in listed:
        assert (K8S / resource).is_file(), f"kustomization lists the missing file {resource}"
    manifests_here = {p.name for p in K8S.glob("*.yaml")} - {"kustomization.yaml"}
    assert manifests_here == set(listed), f"not listed: {manifests_here - set(listed)}"
    for generator in kustomization().get("configMapGenerator", []):
        for file in generator.get("files", []):
            assert (K8S / file.split("=")[-1]).is_file(), file


@pytest.mark.parametrize("service", PACKAGES)
def test_k8s_sets_documented_settings_only(service: str) -> None:
    found = [(doc, c) for s, doc, c in workloads() if s == service]
    assert found, f"no workload runs ling/{service}"
    for doc, container in found:
        env = container_env(container)
        # a variable only there to be expanded in another's value, as $(POD_IP)
        expanded = {m for v in env.values() if isinstance(v, str) for m in EXPANDED.findall(v)}
        extra = set(env) - documented(service) - expanded
        name = doc["metadata"]["name"]
        assert not extra, f"{doc['kind']} {name} sets {extra}, which {service} does not read"


def test_k8s_learners_scale_on_the_sessions_each_drives() -> None:
    """The autoscaler reads a gauge the learner serves, with a status it has; the learners it
    scales share one store (leases), unlike shards."""
    docs = list(manifests())
    (autoscaler,) = [d for d in docs if d["kind"] == "HorizontalPodAutoscaler"]
    (metric,) = autoscaler["spec"]["metrics"]
    served = {m.name for m in learner_metrics.SESSIONS.collect()}
    assert metric["pods"]["metric"]["name"] in served
    assert metric["pods"]["metric"]["selector"]["matchLabels"]["status"] in {
        s.value for s in Status
    }
    (learner,) = [
        d for d in docs if d["kind"] == "Deployment" and d["metadata"]["name"] == "learner"
    ]
    env = container_env(learner["spec"]["template"]["spec"]["containers"][0])
    assert isinstance(env["LING_LEARNER_REDIS_PREFIX"], str)  # one for every pod
    assert env["LING_LEARNER_ADVERTISED_ADDRESS"] == "$(POD_IP):50053"
    assert env["POD_IP"] == {"fieldRef": {"fieldPath": "status.podIP"}}


def test_k8s_grpc_ports_probes_and_services_agree() -> None:
    docs = list(manifests())
    services = {d["metadata"]["name"]: d for d in docs if d["kind"] == "Service"}
    ports: dict[str, int] = {}
    for service, _, container in workloads():
        if service not in GRPC:
            continue
        env = container_env(container)
        port = port_of(grpc_address(service, env))
        named = {p["name"]: p["containerPort"] for p in container["ports"]}
        assert named == {"grpc": port, "metrics": METRICS_PORTS[service]}, service
        for probe in PROBES:
            if probe in container:
                command = probe_command(container, probe, service)
                assert command[-4:-2] == ["grpc", f"127.0.0.1:{port}"], f"{service} {probe}"
        assert "readinessProbe" in container and "livenessProbe" in container, service
        (spec_port,) = services[service]["spec"]["ports"]
        target = spec_port["targetPort"]
        assert named.get(target, target) == port, f"Service {service} misses the pod's port"
        ports[service] = spec_port["port"]
    assert set(ports) == set(GRPC)
    for service, _, container in workloads():
        for setting, value in container_env(container).items():
            if setting.endswith("_ADDRESS") and setting not in LISTENING:
                host, port_text = value.rsplit(":", 1)
                assert ports.get(host) == int(port_text), f"{service}: {setting}={value}"


def test_k8s_ling_pods_are_scraped_where_they_serve_metrics() -> None:
    seen = []
    for service, doc, container in workloads():
        env = container_env(container)
        port = metrics_port(service, env)
        name = doc["metadata"]["name"]
        assert env[METRICS] == f"0.0.0.0:{port}", name
        assert {"name": "metrics", "containerPort": port} in container["ports"], name
        annotations = doc["spec"]["template"]["metadata"]["annotations"]
        assert annotations == {
            "prometheus.io/scrape": "true",
            "prometheus.io/port": str(port),
            "prometheus.io/path": "/metrics",
        }, name
        seen.append(service)
    assert set(seen) == set(PACKAGES)


def test_k8s_prometheus_discovers_the_annotated_pods_of_its_namespace() -> None:
    config = yaml.safe_load((K8S / "prometheus.yml").read_text())
    (discovering,) = [j for j in config["scrape_configs"] if "kubernetes_sd_configs" in j]
    (sd,) = discovering["kubernetes_sd_configs"]
    assert sd == {"role": "pod", "namespaces": {"own_namespace": True}}
    sources = {s for r in discovering["relabel_configs"] for s in r["source_labels"]}
    for annotation in ("scrape", "port", "path"):
        assert f"__meta_kubernetes_pod_annotation_prometheus_io_{annotation}" in sources
    (job,) = [r for r in discovering["relabel_configs"] if r.get("target_label") == "job"]
    assert job["source_labels"] == ["__meta_kubernetes_pod_label_app_kubernetes_io_name"]
    (address,) = [
        r for r in discovering["relabel_configs"] if r.get("target_label") == "__address__"
    ]
    joined = ";".join(("10.1.2.3:50052", "9452"))
    match = re.fullmatch(address["regex"], joined)
    assert match and address["replacement"].replace("$1", match[1]).replace("$2", match[2]) == (
        "10.1.2.3:9452"
    )
    # Listing the namespace's pods is all its ServiceAccount may do.
    docs = {(d["kind"], d["metadata"]["name"]): d for d in manifests()}
    pod = docs[("StatefulSet", "prometheus")]["spec"]["template"]["spec"]
    account = pod["serviceAccountName"]
    (binding,) = [
        d
        for d in docs.values()
        if d["kind"] == "RoleBinding"
        and {"kind": "ServiceAccount", "name": account} in d["subjects"]
    ]
    (rule,) = docs[("Role", binding["roleRef"]["name"])]["rules"]
    assert rule == {"apiGroups": [""], "resources": ["pods"], "verbs": ["get", "list", "watch"]}


def test_k8s_robots_are_the_rosters_one_pod_each_probed_on_the_bus() -> None:
    robots = []
    for service, doc, container in workloads():
        if service != "robot-adapter":
            continue
        assert doc["kind"] == "StatefulSet" and doc["spec"]["replicas"] == 1
        robot = container_env(container)["LING_ROBOT_ID"]
        assert doc["metadata"]["name"] == robot
        robots.append(robot)
        for probe in ("readinessProbe", "livenessProbe"):
            command = probe_command(container, probe, service)
            assert command[-4:-2] == ["alive", pki.robot_identity(robot)], probe
    subjects = json.loads(ROUTER.read_text())["access_control"]["subjects"]
    roster = {s["id"] for s in subjects}
    assert robots and {pki.robot_identity(r) for r in robots} <= roster, "robots not let in"


def certificates() -> dict[str, dict[str, Any]]:
    """cert-manager Certificates' specs by their Secret's name."""
    found = {}
    for doc in manifests():
        if doc["kind"] == "Certificate":
            assert doc["spec"]["issuerRef"]["kind"] in ("Issuer", "ClusterIssuer")
            found[doc["spec"]["secretName"]] = doc["spec"]
    return found


def certificate_of(name: str) -> str:
    """The Secret of the Certificate whose common name is ``name``."""
    (secret,) = [s for s, spec in certificates().items() if spec["commonName"] == name]
    return secret


def secret_mounts(doc: dict[str, Any], container: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Mount path -> the Secret volume mounted there (each read-only)."""
    volumes = {v["name"]: v for v in doc["spec"]["template"]["spec"]["volumes"]}
    mounts = {}
    for mount in container["volumeMounts"]:
        volume = volumes[mount["name"]]
        if "secret" in volume:
            assert mount.get("readOnly") is True, f"{mount['name']} must be read-only"
            mounts[mount["mountPath"]] = volume["secret"]
    return mounts


def test_k8s_certificates_name_their_identity_and_service() -> None:
    for secret, spec in certificates().items():
        name = spec["commonName"]
        assert name.replace("/", ".") in spec["dnsNames"], secret
        usages = set(spec["usages"]) - {"digital signature"}
        server = {"server auth"} if pki.serves(name) else set()
        assert usages == {"client auth", *server}, f"{secret}: {spec['usages']}"
        if name in GRPC:  # its probes dial 127.0.0.1
            assert "127.0.0.1" in spec["ipAddresses"], secret
        assert spec["privateKey"]["algorithm"] == "ECDSA", secret
    router = certificates()[certificate_of(pki.ROUTER)]
    assert ROUTER_HOST in router["dnsNames"], "services dial the router by its Service name"


def test_k8s_mounts_each_container_its_own_credentials_only() -> None:
    for service, doc, container in workloads():
        env = container_env(container)
        mounts = secret_mounts(doc, container)
        own = certificate_of(identity(service, env))
        tls = [v["secretName"] for v in mounts.values() if v["secretName"] in certificates()]
        assert tls == [own], f"{service} mounts {tls}, not its own {own} alone"
        assert credential_files(service) <= set(env), service
        for setting in credential_files(service):
            path = Path(env[setting])
            volume = mounts.get(str(path.parent))
            assert volume is not None, f"{service}: {setting}={path} is in no Secret mount"
            assert volume["secretName"] == ("ling-token-key" if setting == TOKEN else own)
            assert path.name in ("ca.crt", "tls.crt", "tls.key", "token.pub"), path


def test_k8s_router_mounts_its_certificate_where_its_config_says() -> None:
    (doc,) = [
        d
        for d in manifests()
        if d["kind"] == "StatefulSet" and d["metadata"]["name"] == ROUTER_HOST
    ]
    (container,) = doc["spec"]["template"]["spec"]["containers"]
    for name, path in router_files().items():
        volume = secret_mounts(doc, container)[str(Path(path).parent)]
        assert volume["secretName"] == certificate_of(pki.ROUTER)
        keys = {item["path"]: item["key"] for item in volume["items"]}
        assert keys[name] == {"router.crt": "tls.crt", "router.key": "tls.key"}.get(name, name)


def probe_command(container: dict[str, Any], probe: str, service: str) -> list[str]:
    """An exec probe's command: ling.healthcheck run as the container's own identity."""
    command: list[str] = container[probe]["exec"]["command"]
    own = identity(service, container_env(container))
    assert command[:2] == ["env", f"{PROBE}={own}"], f"{service} {probe}: {command}"
    assert command[2:5] == ["python", "-m", "ling.healthcheck"], f"{service} {probe}"
    return command


def test_k8s_has_no_native_grpc_probe() -> None:
    # Kubernetes' grpc: probes speak plaintext; every gRPC server requires mutual TLS.
    for doc in manifests():
        if doc["kind"] in ("Deployment", "StatefulSet"):
            for container in doc["spec"]["template"]["spec"]["containers"]:
                for probe in PROBES:
                    assert "grpc" not in container.get(probe, {}), doc["metadata"]["name"]


def test_k8s_bus_redis_and_pods_are_safe_and_bounded() -> None:
    for *_, container in workloads():
        env = container_env(container)
        assert env["LING_ZENOH_MODE"] == "client"
        assert env["LING_ZENOH_CONNECT"].split(",")[0] == BUS_CONNECT  # the nearest router
    for doc in manifests():
        if doc["kind"] not in ("Deployment", "StatefulSet"):
            continue
        pod = doc["spec"]["template"]["spec"]
        for container in pod["containers"]:
            name = f"{doc['metadata']['name']}/{container['name']}"
            context = {**pod.get("securityContext", {}), **container.get("securityContext", {})}
            assert context.get("runAsNonRoot") is True, f"{name} may run as root"
            resources = container["resources"]
            for kind in ("requests", "limits"):
                assert {"cpu", "memory"} <= set(resources[kind]), f"{name} {kind}"
            if doc["metadata"]["name"] == "redis":
                args = container["args"]
                assert args[args.index("--appendonly") + 1] == "yes"


def test_k8s_startup_probes_allow_the_images_start_period() -> None:
    checked = []
    for service, _, container in workloads():
        if "startupProbe" in container:
            probe = container["startupProbe"]
            window = probe.get("periodSeconds", 10) * probe.get("failureThreshold", 3)
            start = seconds(health_check(image(service)).options["start-period"])
            assert window == start, f"{service}: the probe allows {window} s, the image {start} s"
            checked.append(service)
    assert "translator" in checked, "the translator has no startup probe"


# --- the rendered base (ling_tools.manifests checks it) ---------------------------------------


@pytest.fixture(scope="module")
def rendered() -> list[Doc]:
    """``kubectl kustomize`` of the base: what ``kubectl apply -k`` would send."""
    if shutil.which("kubectl") is None:
        pytest.skip("kubectl is not installed: the kustomization was not rendered")
    return render(K8S)


def test_kustomize_renders_every_manifest(rendered: list[Doc]) -> None:
    written = {(d["kind"], d["metadata"]["name"]) for d in manifests()}
    assert written <= {(d["kind"], d["metadata"]["name"]) for d in rendered}
    generated = [g["name"] for g in kustomization()["configMapGenerator"]]
    maps = set(named(rendered, "ConfigMap")) - set(named(list(manifests()), "ConfigMap"))
    # Generated ConfigMaps carry a hash of their data, so that pods restart when it changes.
    assert sorted(m.rsplit("-", 1)[0] for m in maps) == sorted(generated), maps


def test_rendered_objects_match_their_kinds_schema(rendered: list[Doc]) -> None:
    assert schema_problems(rendered) == []


def test_rendered_objects_refer_to_objects_that_exist(rendered: list[Doc]) -> None:
    assert reference_problems(rendered) == []


#: A field removed by a fault.
DROP = object()
#: Faults put into the rendered base: the object, the dotted path of a field (``pod.`` is the
#: workload's pod, ``container.`` its first container), its new value, and what the validation
#: must say of it.
FAULTS: dict[str, tuple[str, str, object, str]] = {
    "Service selector": (
        "Service translator",
        "spec.selector",
        {"app.kubernetes.io/name": "translater"},
        "matches no workload's pods",
    ),
    "Service targetPort": (
        "Service knowledge",
        "spec.ports.0.targetPort",
        "grcp",
        "targetPort grcp is no port of knowledge",
    ),
    "ConfigMap volume": (
        "StatefulSet zenohd",
        "pod.volumes.0.configMap.name",
        "zenohd-conf",
        "the ConfigMap zenohd-conf is neither",
    ),
    "Secret volume": (
        "Deployment translator",
        "pod.volumes.2.secret.secretName",
        "translator-cert",
        "the Secret translator-cert is neither",
    ),
    "Secret key": (
        "StatefulSet zenohd",
        "pod.volumes.1.secret.items.0.key",
        "ca.pem",
        "has no key ca.pem",
    ),
    "envFrom": (
        "StatefulSet kuri-1",
        "container.envFrom.0.configMapRef.name",
        "ling-bux",
        "the ConfigMap ling-bux is neither",
    ),
    "volumeMount": (
        "Deployment learner",
        "container.volumeMounts.0.name",
        "vars",
        "mounts vars, no volume of its pod",
    ),
    "serviceName": (
        "StatefulSet kuri-1",
        "spec.serviceName",
        "kuri-one",
        "serviceName names no headless Service",
    ),
    "Issuer": ("Certificate kuri-1", "spec.issuerRef.name", "ca", "no Issuer ca"),
    "port range": (
        "Deployment knowledge",
        "container.ports.0.containerPort",
        70000,
        "70000 is not an integer in 1..65535",
    ),
    "two probe handlers": (
        "Deployment translator",
        "container.readinessProbe.tcpSocket",
        {"port": "grpc"},
        "handlers: ['exec', 'tcpSocket'], exactly one wanted",
    ),
    "probe port": (
        "StatefulSet zenohd",
        "container.livenessProbe.tcpSocket.port",
        "zenohd",
        "port 'zenohd' is no port name here",
    ),
    "env value": (
        "Deployment knowledge",
        "container.env.0.value",
        DROP,
        "value or valueFrom: none",
    ),
    "env number": ("StatefulSet kuri-2", "container.env.0.value", 2, "value=2 is not a str"),
    "quantity": (
        "Deployment translator",
        "container.resources.limits.memory",
        "3 GB",
        "memory='3 GB' is not a quantity",
    ),
    "request over limit": (
        "Deployment translator",
        "container.resources.requests.cpu",
        "3",
        "the cpu request is more than its limit",
    ),
    "matchLabels": (
        "Deployment knowledge",
        "spec.selector.matchLabels",
        {"app.kubernetes.io/name": "knowledge", "tier": "grpc"},
        "are not the template's labels",
    ),
    "image": ("StatefulSet redis", "container.image", DROP, "image is missing"),
    "name": ("Service redis", "metadata.name", "Redis", "'Redis' is not a DNS-1123 name"),
    "apiVersion": (
        "StatefulSet zenohd",
        "apiVersion",
        "extensions/v1beta1",
        "apiVersion is not apps/v1",
    ),
    "unknown kind": ("Namespace ling", "kind", "Secret", "no schema for this kind"),
    "usage": ("Certificate router", "spec.usages.0", "server", "unknown usages {'server'}"),
    "roleRef": ("RoleBinding prometheus", "roleRef.name", "prometheuz", "no Role prometheuz"),
    "binding subject": (
        "RoleBinding prometheus",
        "subjects.0.name",
        "prom",
        "the ServiceAccount prom is not rendered",
    ),
    "serviceAccountName": (
        "StatefulSet prometheus",
        "pod.serviceAccountName",
        "prom",
        "the ServiceAccount prom is not rendered",
    ),
    "verb": ("Role prometheus", "rules.0.verbs.1", "lsit", "unknown verbs {'lsit'}"),
    "autoscaled": (
        "HorizontalPodAutoscaler learner",
        "spec.scaleTargetRef.name",
        "learners",
        "scaleTargetRef names no rendered Deployment",
    ),
    "autoscaler bounds": (
        "HorizontalPodAutoscaler learner",
        "spec.minReplicas",
        20,
        "minReplicas is more than maxReplicas",
    ),
    "autoscaler metric": (
        "HorizontalPodAutoscaler learner",
        "spec.metrics.0.pods.metric.name",
        "learner sessions",
        "pods.metric.name is not a Prometheus metric name",
    ),
}


def put(doc: Doc, path: str, value: object) -> None:
    """Set (or with DROP remove) the field at ``path`` of ``doc``."""
    expanded = path.replace("container.", "pod.containers.0.").replace(
        "pod.", "spec.template.spec."
    )
    *parents, last = [int(k) if k.isdigit() else k for k in expanded.split(".")]
    target: Any = doc
    for key in parents:
        target = target[key]
    if value is DROP:
        del target[last]
    else:
        target[last] = value


@pytest.mark.parametrize(
    ("value", "expected"),
    [
        ("9999", "prometheus.io/port='9999' is no containerPort of its pod"),
        (9452, "annotation prometheus.io/port=9452 is not a str"),
    ],
)
def test_validation_finds_a_scrape_port_the_pod_does_not_declare(
    rendered: list[Doc], value: object, expected: str
) -> None:
    docs = copy.deepcopy(rendered)
    (doc,) = [d for d in docs if d["kind"] == "Deployment" and d["metadata"]["name"] == "knowledge"]
    doc["spec"]["template"]["metadata"]["annotations"]["prometheus.io/port"] = value
    problems = schema_problems(docs) + reference_problems(docs)
    assert any(expected in problem for problem in problems), problems


@pytest.mark.parametrize("fault", FAULTS)
def test_validation_finds_a_broken_manifest(rendered: list[Doc], fault: str) -> None:
    which, path, value, expected = FAULTS[fault]
    docs = copy.deepcopy(rendered)
    kind, name = which.split()
    (doc,) = [d for d in docs if d["kind"] == kind and d["metadata"]["name"] == name]
    put(doc, path, value)
    problems = schema_problems(docs) + reference_problems(docs)
    assert any(expected in problem for problem in problems), problems
