"""The deployment files agree with the services they start (deploy/, docs/deploy.md).

Settings: every environment variable that deploy/compose.yaml, the Kubernetes base or the image
sets for a service is one that service reads: a variable of its settings model
(``ling.settings.variables``, the bus's ``LING_ZENOH_*`` included). Images: one stage per service
in deploy/docker/Dockerfile, non-root, with a health check, listening where its
LING_GRPC_ADDRESS says. Compose and Kubernetes: ports, probes and addresses agree with the
images; file lists are complete. Security: the router's config is ling.security.acl's output
(``make docs``); every container joins the bus over TLS and serves and calls gRPC over mutual
TLS with its own certificate, key and the fleet's CA (gRPC services: the token key too), mounted
read-only and nothing else of the PKI; health checks show the container's own identity, and
none is a plaintext native gRPC probe.
"""

from __future__ import annotations

import json
import shlex
import shutil
import subprocess
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import yaml  # type: ignore[import-untyped]

from knowledge.config import KnowledgeSettings
from learner.config import LearnerSettings
from ling.healthcheck import ProbeSettings
from ling.security import acl, pki
from ling.settings import Settings, variables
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
BUS_CONNECT = "tls/zenohd:7447"
ROUTER_HOST = "zenohd"
#: The settings that point a process at its own credentials.
TLS = ("LING_TLS_CA", "LING_TLS_CERT", "LING_TLS_KEY")
TOKEN = "LING_TOKEN_PUBLIC_KEY"
#: The health check's setting that an image sets besides the service's own.
PROBE = "LING_PROBE_IDENTITY"


# --- what the services read -------------------------------------------------------------------


def service_settings(service: str) -> dict[str, str]:
    """The variables of a service's settings model and their defaults."""
    return {v.name: v.default for v in variables(SETTINGS[service])}


def documented(service: str) -> set[str]:
    return set(service_settings(service))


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


def dockerfile_stages() -> tuple[dict[str, Stage], list[str]]:
    """The named stages, and every FROM's base in order."""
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
    stages: dict[str, Stage] = {}
    bases: list[str] = []
    current: Stage | None = None
    for line in logical:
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
    env: dict[str, str]
    expose: list[int]
    user: str | None
    healthcheck: str | None
    entrypoint: list[str] | None
    copies: list[str]


def image(service: str) -> Image:
    """What the image of a service ends up with, its stage's ancestors included."""
    stages, _ = dockerfile_stages()
    assert service in stages, f"deploy/docker/Dockerfile has no stage {service!r}"
    chain: list[Stage] = []
    name = service
    while name in stages:
        chain.insert(0, stages[name])
        name = stages[name].base
    result = Image({}, [], None, None, None, [])
    for stage in chain:
        for keyword, rest in stage.instructions:
            if keyword == "ENV":
                for word in shlex.split(rest):
                    name, _, value = word.partition("=")
                    result.env[name] = value
            elif keyword == "EXPOSE":
                result.expose += [int(p.split("/")[0]) for p in rest.split()]
            elif keyword == "USER":
                result.user = rest
            elif keyword == "HEALTHCHECK":
                result.healthcheck = rest
            elif keyword == "ENTRYPOINT":
                result.entrypoint = json.loads(rest)
            elif keyword == "COPY":
                result.copies.append(rest)
    return result


def grpc_address(service: str, env: dict[str, Any]) -> str:
    """LING_GRPC_ADDRESS as set for a container, else as its image sets it."""
    return str(env.get("LING_GRPC_ADDRESS", image(service).env["LING_GRPC_ADDRESS"]))


def test_one_dockerfile_picks_the_service_stage() -> None:
    stages, bases = dockerfile_stages()
    assert bases[-1] == "${SERVICE}", "the last stage must be FROM ${SERVICE}"
    assert set(PACKAGES) <= set(stages)


@pytest.mark.parametrize("service", PACKAGES)
def test_image_runs_the_service_as_non_root_with_a_health_check(service: str) -> None:
    built = image(service)
    assert built.entrypoint == ["python", "-m", PACKAGES[service]]
    assert built.user is not None, "no USER: the image would run as root"
    uid = built.user.split(":")[0]
    # Kubernetes' runAsNonRoot can check a numeric user only.
    assert uid.isdigit() and int(uid) != 0, f"USER {built.user} is root or not numeric"
    assert built.healthcheck is not None and "python -m ling.healthcheck" in built.healthcheck
    if service in GRPC:
        assert "ling.healthcheck grpc" in built.healthcheck
        assert "${LING_GRPC_ADDRESS##*:}" in built.healthcheck
        assert built.env[PROBE] == service, "the check must show the service's own certificate"
    else:
        assert 'alive "robot-adapter/${LING_ROBOT_ID' in built.healthcheck
        assert f'{PROBE}="robot-adapter/${{LING_ROBOT_ID' in built.healthcheck


@pytest.mark.parametrize("service", PACKAGES)
def test_image_listens_where_it_says(service: str) -> None:
    built = image(service)
    if service not in GRPC:
        assert built.expose == [] and "LING_GRPC_ADDRESS" not in built.env
        return
    address = built.env["LING_GRPC_ADDRESS"]
    assert address.startswith("0.0.0.0:"), "in a container gRPC must listen on every interface"
    assert built.expose == [port_of(address)]
    default = service_settings(service)["LING_GRPC_ADDRESS"]
    assert port_of(default) == port_of(address), f"the image moved {service} off {default}"


@pytest.mark.parametrize("service", PACKAGES)
def test_image_sets_documented_settings_only(service: str) -> None:
    names = {n for n in image(service).env if n.startswith("LING_")}
    # The health check (ProbeSettings) runs in the image too: the identity it shows.
    allowed = documented(service) | {PROBE}
    assert PROBE in {v.name for v in variables(ProbeSettings)}
    assert names <= allowed, names - allowed


# --- Compose ----------------------------------------------------------------------------------


def compose() -> dict[str, Any]:
    data: dict[str, Any] = yaml.safe_load(COMPOSE.read_text())
    return data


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
            if setting.endswith("_ADDRESS") and setting != "LING_GRPC_ADDRESS":
                host, port = value.rsplit(":", 1)
                assert host in services, f"{name}: {setting}={value} names no service"
                target = services[host]["build"]["args"]["SERVICE"]
                assert int(port) == port_of(image(target).env["LING_GRPC_ADDRESS"]), setting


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


def router_args() -> list[str]:
    """The arguments of ling.security.acl that `make docs` writes the router's config with."""
    for line in MAKEFILE.read_text().splitlines():
        name, _, value = line.partition(":=")
        if name.strip() == "ROUTER_ARGS":
            return shlex.split(value)
    raise AssertionError("the Makefile sets no ROUTER_ARGS")


def test_router_config_is_the_generators(capsys: pytest.CaptureFixture[str]) -> None:
    assert acl.main(router_args()) == 0
    assert ROUTER.read_text() == capsys.readouterr().out, f"{ROUTER} is stale: make docs"
    assert (K8S / "router.json5").read_bytes() == ROUTER.read_bytes(), (
        "deploy/k8s/base/router.json5 must be a copy of deploy/zenoh/router.json5: make docs"
    )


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


def workloads() -> Iterator[tuple[str, dict[str, Any], dict[str, Any]]]:
    """(LING service, workload, its container) for every workload that runs a LING image."""
    for doc in manifests():
        if doc["kind"] not in ("Deployment", "StatefulSet"):
            continue
        for container in doc["spec"]["template"]["spec"]["containers"]:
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
        extra = set(container_env(container)) - documented(service)
        name = doc["metadata"]["name"]
        assert not extra, f"{doc['kind']} {name} sets {extra}, which {service} does not read"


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
        assert list(named.values()) == [port], service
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
            if setting.endswith("_ADDRESS") and setting != "LING_GRPC_ADDRESS":
                host, port_text = value.rsplit(":", 1)
                assert ports.get(host) == int(port_text), f"{service}: {setting}={value}"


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
        d for d in manifests() if d["kind"] == "Deployment" and d["metadata"]["name"] == ROUTER_HOST
    ]
    (container,) = doc["spec"]["template"]["spec"]["containers"]
    for name, path in router_files().items():
        volume = secret_mounts(doc, container)[str(Path(path).parent)]
        assert volume["secretName"] == certificate_of(pki.ROUTER)
        keys = {item["path"]: item["key"] for item in volume["items"]}
        assert keys[name] == {"router.crt": "tls.crt", "router.key": "tls.key"}.get(name, name)


PROBES = ("readinessProbe", "livenessProbe", "startupProbe")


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
        assert (env["LING_ZENOH_MODE"], env["LING_ZENOH_CONNECT"]) == ("client", BUS_CONNECT)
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


def test_kustomize_renders() -> None:
    kubectl = shutil.which("kubectl")
    if kubectl is None:
        pytest.skip("kubectl is not installed: the kustomization was not rendered")
    rendered = subprocess.run(
        [kubectl, "kustomize", str(K8S)], capture_output=True, text=True, timeout=60, check=True
    ).stdout
    docs = [d for d in yaml.safe_load_all(rendered) if d]
    generated = {d["metadata"]["name"] for d in docs if d["kind"] == "ConfigMap"}
    for doc in docs:
        if doc["kind"] != "Namespace":
            assert doc["metadata"]["namespace"] == "ling", doc["metadata"]["name"]
        if doc["kind"] in ("Deployment", "StatefulSet"):
            pod = doc["spec"]["template"]["spec"]
            refs = [v["configMap"]["name"] for v in pod.get("volumes", []) if "configMap" in v]
            for container in pod["containers"]:
                refs += [s["configMapRef"]["name"] for s in container.get("envFrom", [])]
            assert set(refs) <= generated, set(refs) - generated
