"""Kubernetes manifests checked offline, as ``kubectl kustomize`` renders them: each object
against its kind's schema, and what objects refer to.

No API server and no network (no schema download): a schema here is the fields a kind must
have, with their types and ranges, as the Kubernetes and cert-manager APIs define them; each
kind rendered must have one. References: what a Service, a volume, an envFrom or a
StatefulSet names must be rendered too, or be a Secret that a Certificate or deploy/README.md
makes; a pod's ServiceAccount, and a RoleBinding's Role and ServiceAccounts, must be
rendered; a pod annotated for Prometheus (``prometheus.io/scrape``) must declare the port its
``prometheus.io/port`` names. For the base and for an overlay of one's own, before ``kubectl
apply -k``:

  python -m ling_tools.manifests [DIR]     default deploy/k8s/base; exit 1 with the problems

tests/unit/test_deploy.py runs it on the base, and on copies broken on purpose.
"""

from __future__ import annotations

import argparse
import ipaddress
import re
import shlex
import shutil
import subprocess
import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from decimal import Decimal
from pathlib import Path
from typing import Any

import yaml  # type: ignore[import-untyped]

DEPLOY = Path(__file__).resolve().parents[3] / "deploy"
PROBES = ("readinessProbe", "livenessProbe", "startupProbe")

Doc = dict[str, Any]

DNS_LABEL = r"[a-z0-9]([-a-z0-9]*[a-z0-9])?"
DNS_SUBDOMAIN = rf"{DNS_LABEL}(\.{DNS_LABEL})*"
#: A container port's name (IANA_SVC_NAME): up to 15 characters, a letter among them.
PORT_NAME = re.compile(r"(?=.*[a-z])[a-z0-9]([-a-z0-9]*[a-z0-9])?")
METRIC_NAME = r"[a-zA-Z_:][a-zA-Z0-9_:]*"
LABEL_VALUE = re.compile(r"(([A-Za-z0-9][-A-Za-z0-9_.]*)?[A-Za-z0-9])?")
CONFIG_KEY = re.compile(r"[-._a-zA-Z0-9]+")
QUANTITY = re.compile(r"([0-9]+(?:\.[0-9]*)?|\.[0-9]+)([eE][-+]?[0-9]+|[mkMGTPE]|[KMGTPE]i)?")
SUFFIXES = {
    "": Decimal(1),
    "m": Decimal("0.001"),
    **{s: Decimal(1000) ** (n + 1) for n, s in enumerate("kMGTPE")},
    **{s + "i": Decimal(1024) ** (n + 1) for n, s in enumerate("KMGTPE")},
}
PROBE_HANDLERS = ("exec", "httpGet", "tcpSocket", "grpc")
VOLUME_SOURCES = ("emptyDir", "configMap", "secret", "persistentVolumeClaim", "projected")
ENV_SOURCES = ("fieldRef", "configMapKeyRef", "secretKeyRef", "resourceFieldRef")
ISSUER_TYPES = ("ca", "selfSigned", "acme", "vault", "venafi")
#: cert-manager's key usages (cert-manager.io/v1 KeyUsage).
KEY_USAGES = {
    *("signing", "digital signature", "content commitment", "key encipherment"),
    *("key agreement", "data encipherment", "cert sign", "crl sign", "encipher only"),
    *("decipher only", "any", "server auth", "client auth", "code signing"),
    *("email protection", "s/mime", "ipsec end system", "ipsec tunnel", "ipsec user"),
    *("timestamping", "ocsp signing", "microsoft sgc", "netscape sgc"),
}
#: cert-manager's key sizes by algorithm, its default first (Ed25519 takes none).
KEY_SIZES: dict[str, tuple[int | None, ...]] = {
    "RSA": (2048, 3072, 4096, 8192),
    "ECDSA": (256, 384, 521),
    "Ed25519": (None,),
}
#: The keys of a Secret that a cert-manager Certificate makes.
CERTIFICATE_KEYS = {"ca.crt", "tls.crt", "tls.key"}
RBAC = "rbac.authorization.k8s.io"
#: The verbs a Role's rule may grant (Kubernetes' API verbs, ``*`` for all).
VERBS = {"get", "list", "watch", "create", "update", "patch", "delete", "deletecollection", "*"}
#: Prometheus's pod annotations (its conventional Kubernetes scrape configuration).
SCRAPE = "prometheus.io/scrape"
SCRAPE_PORT = "prometheus.io/port"
SCRAPE_PATH = "prometheus.io/path"


@dataclass
class Problems:
    """What is wrong with the rendered objects, one line each, collected rather than raised."""

    found: list[str] = field(default_factory=list)

    def check(self, ok: object, where: str, message: str) -> bool:
        if not ok:
            self.found.append(f"{where}: {message}")
        return bool(ok)

    def get(self, where: str, obj: object, path: str, kind: type | tuple[type, ...]) -> Any:
        """The field at the dotted ``path`` if it is there with the type ``kind``, else None."""
        value = obj
        for key in path.split("."):
            if not isinstance(value, dict) or key not in value:
                self.found.append(f"{where}: {path} is missing")
                return None
            value = value[key]
        is_kind = isinstance(value, kind) and not (isinstance(value, bool) and kind is int)
        wanted = kind.__name__ if isinstance(kind, type) else "/".join(k.__name__ for k in kind)
        return value if self.check(is_kind, where, f"{path}={value!r} is not a {wanted}") else None

    def name(self, where: str, value: object, pattern: str, limit: int) -> None:
        ok = isinstance(value, str) and len(value) <= limit and re.fullmatch(pattern, value)
        self.check(ok, where, f"{value!r} is not a DNS-1123 name (at most {limit} characters)")

    def number(self, where: str, value: object, low: int, high: int = 2**31 - 1) -> None:
        ok = type(value) is int and low <= value <= high
        self.check(ok, where, f"{value!r} is not an integer in {low}..{high}")

    def port(self, where: str, value: object, names: set[str] | None = None) -> None:
        """A port number, or a port's name (one of ``names`` where they are known)."""
        if isinstance(value, str):
            ok = (
                len(value) <= 15
                and PORT_NAME.fullmatch(value)
                and (names is None or value in names)
            )
            self.check(
                ok, where, f"port {value!r} is no port name{'' if names is None else ' here'}"
            )
        else:
            self.number(where, value, 1, 65535)

    def one_of(self, where: str, obj: Doc, keys: Iterable[str], what: str) -> str | None:
        present = [k for k in keys if k in obj]
        ok = self.check(
            len(present) == 1, where, f"{what}: {present or 'none'}, exactly one wanted"
        )
        return present[0] if ok else None


def quantity(value: object) -> Decimal | None:
    """A Kubernetes quantity (500m, 1Gi, 2, 1e3) as a number, None if it is not one."""
    if type(value) in (int, float):
        return Decimal(str(value))
    match = QUANTITY.fullmatch(value) if isinstance(value, str) else None
    if match is None:
        return None
    number, suffix = Decimal(match[1]), match[2] or ""
    if len(suffix) > 1 and suffix[0] in "eE":  # an exponent, not the suffix E (exa)
        return number * Decimal(10) ** int(suffix[1:])
    return number * SUFFIXES[suffix]


def check_labels(p: Problems, where: str, labels: object) -> None:
    if not p.check(isinstance(labels, dict), where, "labels are not a mapping"):
        return
    assert isinstance(labels, dict)
    for key, value in labels.items():
        prefix, _, name = str(key).rpartition("/")
        p.name(f"{where} label {key}", prefix or "a", DNS_SUBDOMAIN, 253)
        ok = len(name) <= 63 and LABEL_VALUE.fullmatch(name) and name
        p.check(ok, where, f"label key {key!r} is not a qualified name")
        valid = isinstance(value, str) and len(value) <= 63 and LABEL_VALUE.fullmatch(value)
        p.check(valid, where, f"label {key}={value!r} is not a label value")


def check_quantities(p: Problems, where: str, quantities: Doc) -> dict[str, Decimal]:
    parsed = {}
    for resource, value in quantities.items():
        number = quantity(value)
        if p.check(number is not None, where, f"{resource}={value!r} is not a quantity"):
            assert number is not None
            parsed[resource] = number
    return parsed


def check_nothing(p: Problems, where: str, doc: Doc) -> None:
    """Kinds whose metadata is all they have (Namespace)."""


def check_config_map(p: Problems, where: str, doc: Doc) -> None:
    for key, value in doc.get("data", {}).items():
        p.check(CONFIG_KEY.fullmatch(key), where, f"data key {key!r} is not a ConfigMap key")
        p.check(isinstance(value, str), where, f"data {key} is not a string")


#: A Service's ``trafficDistribution`` values (Kubernetes 1.31 on).
TRAFFIC_DISTRIBUTIONS = ("PreferClose", "PreferSameZone", "PreferSameNode")


def check_service(p: Problems, where: str, doc: Doc) -> None:
    spec = p.get(where, doc, "spec", dict) or {}
    distribution = spec.get("trafficDistribution", TRAFFIC_DISTRIBUTIONS[0])
    p.check(distribution in TRAFFIC_DISTRIBUTIONS, where,
            f"trafficDistribution {distribution!r} is none of {TRAFFIC_DISTRIBUTIONS}")  # fmt: skip
    check_labels(p, f"{where} selector", p.get(where, doc, "spec.selector", dict) or {})
    ports = spec.get("ports", [])
    headless = spec.get("clusterIP") == "None"
    p.check(ports or headless, where, "spec.ports is empty, and the Service is not headless")
    p.check(len(ports) < 2 or all("name" in x for x in ports), where, "ports must be named")
    for port in ports:
        at = f"{where} port {port.get('name', '')}"
        p.port(at, p.get(at, port, "port", int))
        p.port(at, port.get("targetPort", port.get("port")))
        p.check(port.get("protocol", "TCP") in ("TCP", "UDP", "SCTP"), at, "unknown protocol")


def check_workload(p: Problems, where: str, doc: Doc) -> None:
    """A Deployment or a StatefulSet: its selector, replicas, annotations and pod."""
    match = p.get(where, doc, "spec.selector.matchLabels", dict) or {}
    labels = p.get(where, doc, "spec.template.metadata.labels", dict) or {}
    check_labels(p, f"{where} template", labels)
    annotations = doc.get("spec", {}).get("template", {}).get("metadata", {}).get("annotations")
    check_scrape_annotations(p, f"{where} template", annotations or {})
    subset = match and match.items() <= labels.items()
    p.check(subset, where, f"spec.selector.matchLabels {match} are not the template's labels")
    if "replicas" in doc.get("spec", {}):
        p.number(f"{where} replicas", doc["spec"]["replicas"], 0)
    pod = p.get(where, doc, "spec.template.spec", dict)
    if pod is not None:
        check_pod(p, where, pod)


def check_scrape_annotations(p: Problems, where: str, annotations: Doc) -> None:
    """Annotations are strings (the API takes no numbers or booleans); Prometheus's are a
    true or false, a port number and an absolute path."""
    for key, value in annotations.items():
        p.check(isinstance(value, str), where, f"annotation {key}={value!r} is not a str")
    scrape = annotations.get(SCRAPE, "false")
    p.check(scrape in ("true", "false"), where, f"{SCRAPE}={scrape!r} is not true or false")
    if SCRAPE_PORT in annotations:
        port = str(annotations[SCRAPE_PORT])
        p.number(f"{where} {SCRAPE_PORT}", int(port) if port.isdigit() else port, 1, 65535)
    path = annotations.get(SCRAPE_PATH, "/metrics")
    p.check(str(path).startswith("/"), where, f"{SCRAPE_PATH}={path!r} is not an absolute path")


def check_stateful_set(p: Problems, where: str, doc: Doc) -> None:
    check_workload(p, where, doc)
    p.get(where, doc, "spec.serviceName", str)
    for claim in doc["spec"].get("volumeClaimTemplates", []):
        at = f"{where} claim {claim.get('metadata', {}).get('name')}"
        p.name(at, p.get(at, claim, "metadata.name", str), DNS_SUBDOMAIN, 253)
        p.check(p.get(at, claim, "spec.accessModes", list), at, "spec.accessModes is empty")
        check_quantities(p, at, p.get(at, claim, "spec.resources.requests", dict) or {})


def check_pod(p: Problems, where: str, pod: Doc) -> None:
    containers = p.get(where, pod, "containers", list) or []
    p.check(containers, where, "the pod has no containers")
    volumes = pod.get("volumes", [])
    for kind, items in (("container", containers), ("volume", volumes)):
        names = [item.get("name") for item in items]
        p.check(len(names) == len(set(names)), where, f"{kind} names repeat: {names}")
    for volume in volumes:
        check_volume(p, f"{where} volume {volume.get('name')}", volume)
    for container in containers:
        check_container(p, f"{where} container {container.get('name')}", container)
    for key in ("runAsUser", "runAsGroup", "fsGroup"):
        if key in pod.get("securityContext", {}):
            p.number(f"{where} securityContext.{key}", pod["securityContext"][key], 0)


def check_volume(p: Problems, where: str, volume: Doc) -> None:
    p.name(where, volume.get("name"), DNS_LABEL, 63)
    source = p.one_of(where, volume, VOLUME_SOURCES, "volume sources")
    spec = volume.get(source or "", {}) or {}
    if "sizeLimit" in spec:
        check_quantities(p, where, {"sizeLimit": spec["sizeLimit"]})
    if "defaultMode" in spec:
        p.number(f"{where} defaultMode", spec["defaultMode"], 0, 0o777)
    for item in spec.get("items", []):
        path = p.get(where, item, "path", str) or ""
        p.get(where, item, "key", str)
        ok = not path.startswith("/") and ".." not in path.split("/")
        p.check(ok, where, f"item path {path!r} is not a relative path inside the volume")


def check_container(p: Problems, where: str, container: Doc) -> None:
    p.name(where, container.get("name"), DNS_LABEL, 63)
    p.check(p.get(where, container, "image", str), where, "image is empty")
    ports = container.get("ports", [])
    names = {port["name"] for port in ports if "name" in port}
    p.check(len(names) == len([x for x in ports if "name" in x]), where, "port names repeat")
    for port in ports:
        p.port(f"{where} containerPort", port.get("containerPort"))
        if "name" in port:
            p.port(f"{where} port name", port["name"])
    for probe in PROBES:
        if probe in container:
            check_probe(p, f"{where} {probe}", container[probe], names)
    for item in container.get("env", []):
        check_env(p, f"{where} env {item.get('name')}", item)
    for source in container.get("envFrom", []):
        kind = p.one_of(f"{where} envFrom", source, ("configMapRef", "secretRef"), "sources")
        p.get(f"{where} envFrom", source, f"{kind}.name", str) if kind else None
    for mount in container.get("volumeMounts", []):
        p.get(where, mount, "name", str)
        path = p.get(where, mount, "mountPath", str) or ""
        p.check(path.startswith("/"), where, f"mountPath {path!r} is not absolute")
    for key in ("command", "args"):
        words = container.get(key, [])
        p.check(all(isinstance(w, str) for w in words), where, f"{key} has a word not a string")
    check_resources(p, f"{where} resources", container.get("resources", {}))


def check_probe(p: Problems, where: str, probe: Doc, port_names: set[str]) -> None:
    handler = p.one_of(where, probe, PROBE_HANDLERS, "handlers")
    if handler == "exec":
        command = p.get(where, probe, "exec.command", list) or []
        ok = command and all(isinstance(word, str) for word in command)
        p.check(ok, where, f"exec.command {command} is not a list of strings")
    elif handler is not None:
        p.port(where, probe[handler].get("port"), port_names)
    for key in ("periodSeconds", "timeoutSeconds", "failureThreshold", "successThreshold"):
        if key in probe:
            p.number(f"{where} {key}", probe[key], 1)
    if "initialDelaySeconds" in probe:
        p.number(f"{where} initialDelaySeconds", probe["initialDelaySeconds"], 0)


def check_env(p: Problems, where: str, item: Doc) -> None:
    p.get(where, item, "name", str)
    source = p.one_of(where, item, ("value", "valueFrom"), "value or valueFrom")
    if source == "value":
        p.get(where, item, "value", str)  # the API takes no numbers: quote them
    elif source == "valueFrom":
        p.one_of(where, item["valueFrom"], ENV_SOURCES, "valueFrom sources")


def check_resources(p: Problems, where: str, resources: Doc) -> None:
    requests = check_quantities(p, where, resources.get("requests", {}))
    limits = check_quantities(p, where, resources.get("limits", {}))
    for resource, limit in limits.items():
        ok = requests.get(resource, limit) <= limit
        p.check(ok, where, f"the {resource} request is more than its limit")


def check_issuer(p: Problems, where: str, doc: Doc) -> None:
    spec = p.get(where, doc, "spec", dict) or {}
    if p.one_of(where, spec, ISSUER_TYPES, "issuer types") == "ca":
        p.get(where, spec, "ca.secretName", str)


def check_certificate(p: Problems, where: str, doc: Doc) -> None:
    spec = p.get(where, doc, "spec", dict) or {}
    p.name(f"{where} secretName", p.get(where, spec, "secretName", str), DNS_SUBDOMAIN, 253)
    p.get(where, spec, "issuerRef.name", str)
    kind = spec.get("issuerRef", {}).get("kind", "Issuer")
    p.check(kind in ("Issuer", "ClusterIssuer"), where, f"issuerRef.kind {kind}")
    common = spec.get("commonName", "")
    p.check(isinstance(common, str) and len(common) <= 64, where, "commonName over 64 characters")
    names = spec.get("dnsNames", [])
    p.check(names or common, where, "neither dnsNames nor a commonName")
    for name in names:
        p.name(f"{where} dnsName", name.removeprefix("*."), DNS_SUBDOMAIN, 253)
    for address in spec.get("ipAddresses", []):
        p.check(is_ip(address), where, f"ipAddresses: {address!r} is not an IP address")
    unknown = set(spec.get("usages", [])) - KEY_USAGES
    p.check(not unknown, where, f"unknown usages {unknown}")
    key = spec.get("privateKey", {})
    algorithm = key.get("algorithm", "RSA")
    sizes = KEY_SIZES.get(algorithm, ())
    p.check(sizes, where, f"unknown privateKey.algorithm {algorithm}")
    size = key.get("size", sizes[0] if sizes else None)
    p.check(size in sizes, where, f"{algorithm} keys have no size {size}")
    p.check(key.get("encoding", "PKCS1") in ("PKCS1", "PKCS8"), where, "privateKey.encoding")
    policy = key.get("rotationPolicy", "Never")
    p.check(policy in ("Never", "Always"), where, "privateKey.rotationPolicy")


def check_role(p: Problems, where: str, doc: Doc) -> None:
    rules = p.get(where, doc, "rules", list) or []
    for n, rule in enumerate(rules):
        at = f"{where} rule {n}"
        for key in ("apiGroups", "resources", "verbs"):
            words = p.get(at, rule, key, list) or []
            p.check(all(isinstance(w, str) for w in words), at, f"{key} has a word not a string")
        unknown = set(rule.get("verbs", [])) - VERBS
        p.check(not unknown, at, f"unknown verbs {unknown}")


def check_role_binding(p: Problems, where: str, doc: Doc) -> None:
    p.check(p.get(where, doc, "roleRef.apiGroup", str) == RBAC, where, f"roleRef.apiGroup: {RBAC}")
    kind = p.get(where, doc, "roleRef.kind", str)
    p.check(kind in ("Role", "ClusterRole"), where, f"roleRef.kind {kind} is no role")
    p.get(where, doc, "roleRef.name", str)
    for subject in p.get(where, doc, "subjects", list) or []:
        kind = subject.get("kind")
        p.check(kind in ("ServiceAccount", "User", "Group"), where, f"subject kind {kind}")
        p.get(where, subject, "name", str)


def check_autoscaler(p: Problems, where: str, doc: Doc) -> None:
    """A HorizontalPodAutoscaler (autoscaling/v2): its bounds, and each metric's name and
    target; what it scales is a reference (``check_autoscaler_refs``)."""
    low = p.get(where, doc, "spec.minReplicas", int)
    high = p.get(where, doc, "spec.maxReplicas", int)
    p.number(where, low, 1)
    p.number(where, high, 1)
    if isinstance(low, int) and isinstance(high, int):
        p.check(low <= high, where, "minReplicas is more than maxReplicas")
    for n, metric in enumerate(p.get(where, doc, "spec.metrics", list) or []):
        at = f"{where} metric {n}"
        kind = p.get(at, metric, "type", str)
        if not p.check(kind == "Pods", at, f"type {kind!r}: only Pods metrics are checked"):
            continue
        p.check(re.fullmatch(METRIC_NAME, str(p.get(at, metric, "pods.metric.name", str))), at,
                "pods.metric.name is not a Prometheus metric name")  # fmt: skip
        target = p.get(at, metric, "pods.target.type", str)
        p.check(target == "AverageValue", at, f"a Pods target is AverageValue, not {target!r}")
        p.check(quantity(p.get(at, metric, "pods.target.averageValue", str)), at,
                "pods.target.averageValue is not a quantity")  # fmt: skip


def check_disruption_budget(p: Problems, where: str, doc: Doc) -> None:
    """A PodDisruptionBudget (policy/v1): its selector, and one bound, a count or a percentage;
    the pods it selects are a reference (``check_disruption_budget_refs``)."""
    spec = p.get(where, doc, "spec", dict) or {}
    check_labels(p, f"{where} selector", p.get(where, doc, "spec.selector.matchLabels", dict) or {})
    bound = p.one_of(where, spec, ("minAvailable", "maxUnavailable"), "bounds")
    if bound is not None:
        value = spec[bound]
        ok = (type(value) is int and value >= 0) or bool(re.fullmatch(r"[0-9]+%", str(value)))
        p.check(ok, where, f"{bound}={value!r} is not a count or a percentage")


def is_ip(text: object) -> bool:
    try:
        ipaddress.ip_address(str(text))
    except ValueError:
        return False
    return True


#: Each kind the base may render: its apiVersion and its schema. A kind not here fails.
SCHEMAS: dict[str, tuple[str, Callable[[Problems, str, Doc], None]]] = {
    "Namespace": ("v1", check_nothing),
    "ServiceAccount": ("v1", check_nothing),
    "ConfigMap": ("v1", check_config_map),
    "Service": ("v1", check_service),
    "Deployment": ("apps/v1", check_workload),
    "StatefulSet": ("apps/v1", check_stateful_set),
    "Issuer": ("cert-manager.io/v1", check_issuer),
    "Certificate": ("cert-manager.io/v1", check_certificate),
    "Role": (f"{RBAC}/v1", check_role),
    "RoleBinding": (f"{RBAC}/v1", check_role_binding),
    "HorizontalPodAutoscaler": ("autoscaling/v2", check_autoscaler),
    "PodDisruptionBudget": ("policy/v1", check_disruption_budget),
}
#: Names that are DNS-1123 labels, not subdomains (they become host names).
LABEL_NAMED = ("Namespace", "Service", "StatefulSet")


def schema_problems(docs: list[Doc]) -> list[str]:
    p = Problems()
    for doc in docs:
        kind = doc.get("kind", "")
        where = f"{kind} {doc.get('metadata', {}).get('name')}"
        if not p.check(kind in SCHEMAS, where, "no schema for this kind: add one to SCHEMAS"):
            continue
        version, check = SCHEMAS[kind]
        p.check(doc.get("apiVersion") == version, where, f"apiVersion is not {version}")
        name = p.get(where, doc, "metadata.name", str)
        pattern, limit = (DNS_LABEL, 63) if kind in LABEL_NAMED else (DNS_SUBDOMAIN, 253)
        p.name(where, name, pattern, limit)
        if kind != "Namespace":
            p.check(doc["metadata"].get("namespace") == "ling", where, "not in namespace ling")
        check_labels(p, where, doc["metadata"].get("labels", {}))
        check(p, where, doc)
    return p.found


# --- references -------------------------------------------------------------------------------


def named(docs: list[Doc], *kinds: str) -> dict[str, Doc]:
    """The rendered objects of ``kinds`` by their name."""
    return {d["metadata"]["name"]: d for d in docs if d["kind"] in kinds}


def pod_of(workload: Doc) -> Doc:
    spec: Doc = workload["spec"]["template"]["spec"]
    return spec


def selects(selector: Doc, workload: Doc) -> bool:
    labels = workload["spec"]["template"]["metadata"].get("labels", {})
    return bool(selector) and selector.items() <= labels.items()


def container_ports(workload: Doc) -> set[int | str]:
    """A workload's container ports, by number and by name."""
    ports = [port for c in pod_of(workload)["containers"] for port in c.get("ports", [])]
    return {port["containerPort"] for port in ports} | {p["name"] for p in ports if "name" in p}


def hand_made_secrets() -> dict[str, set[str]]:
    """The Secrets deploy/README.md has made by hand (kubectl create secret): name -> keys."""
    secrets: dict[str, set[str]] = {}
    for line in (DEPLOY / "README.md").read_text().splitlines():
        if not line.startswith("kubectl -n ling create secret "):
            continue
        kind, name, *options = shlex.split(line.split(" #")[0])[5:]
        keys = {"tls.crt", "tls.key"} if kind == "tls" else set()
        for option in options:
            flag, _, value = option.partition("=")
            if flag in ("--from-file", "--from-literal"):
                key, _, source = value.partition("=")
                keys.add(key if source or flag == "--from-literal" else Path(key).name)
        secrets[name] = keys
    return secrets


def known_secrets(docs: list[Doc]) -> dict[str, set[str]]:
    """Every Secret the pods may name: a Certificate's, or one made by hand; name -> keys."""
    made = {c["spec"]["secretName"]: CERTIFICATE_KEYS for c in named(docs, "Certificate").values()}
    return {**hand_made_secrets(), **made}


def check_ref(
    p: Problems, where: str, kind: str, name: str, keys: Iterable[str], known: dict[str, set[str]]
) -> None:
    """``name`` is a ConfigMap or Secret in ``known`` that has each of ``keys``."""
    if p.check(name in known, where, f"the {kind} {name} is neither rendered nor made"):
        missing = set(keys) - known[name]
        p.check(not missing, where, f"the {kind} {name} has no key {', '.join(sorted(missing))}")


def check_service_refs(p: Problems, docs: list[Doc]) -> None:
    """Each Service selects the pods of a workload, at a port each of them has."""
    workloads = named(docs, "Deployment", "StatefulSet").values()
    for name, service in named(docs, "Service").items():
        where = f"Service {name}"
        selector = service["spec"].get("selector", {})
        selected = [w for w in workloads if selects(selector, w)]
        p.check(selected, where, f"selector {selector} matches no workload's pods")
        for port in service["spec"].get("ports", []):
            target = port.get("targetPort", port["port"])
            for workload in selected:
                ok = target in container_ports(workload)
                p.check(
                    ok, where, f"targetPort {target} is no port of {workload['metadata']['name']}"
                )


def check_stateful_set_refs(p: Problems, docs: list[Doc]) -> None:
    """Each StatefulSet's serviceName is a headless Service that selects its pods."""
    services = named(docs, "Service")
    for name, workload in named(docs, "StatefulSet").items():
        governing = services.get(workload["spec"].get("serviceName", ""), {}).get("spec", {})
        selector = governing.get("selector", {})
        ok = governing.get("clusterIP") == "None" and selects(selector, workload)
        p.check(ok, f"StatefulSet {name}", "serviceName names no headless Service of its pods")


def check_pod_refs(p: Problems, docs: list[Doc]) -> None:
    """Volumes, mounts, envFrom and valueFrom name what exists."""
    maps = {name: set(d.get("data", {})) for name, d in named(docs, "ConfigMap").items()}
    secrets = known_secrets(docs)
    for name, workload in named(docs, "Deployment", "StatefulSet").items():
        where = f"{workload['kind']} {name}"
        pod = pod_of(workload)
        for volume in pod.get("volumes", []):
            keys = [
                item["key"]
                for source in volume.values()
                if isinstance(source, dict)
                for item in source.get("items", [])
            ]
            if "configMap" in volume:
                check_ref(p, where, "ConfigMap", volume["configMap"]["name"], keys, maps)
            if "secret" in volume:
                check_ref(p, where, "Secret", volume["secret"]["secretName"], keys, secrets)
        claims = [c["metadata"]["name"] for c in workload["spec"].get("volumeClaimTemplates", [])]
        volumes = {v["name"] for v in pod.get("volumes", [])} | set(claims)
        for container in pod["containers"]:
            at = f"{where} container {container['name']}"
            for mount in container.get("volumeMounts", []):
                p.check(
                    mount["name"] in volumes, at, f"mounts {mount['name']}, no volume of its pod"
                )
            for source in container.get("envFrom", []):
                if "configMapRef" in source:
                    check_ref(p, at, "ConfigMap", source["configMapRef"]["name"], [], maps)
                if "secretRef" in source:
                    check_ref(p, at, "Secret", source["secretRef"]["name"], [], secrets)
            for item in container.get("env", []):
                ref = item.get("valueFrom", {})
                for key, kind, known in (
                    ("configMapKeyRef", "ConfigMap", maps),
                    ("secretKeyRef", "Secret", secrets),
                ):
                    if key in ref:
                        check_ref(p, at, kind, ref[key]["name"], [ref[key]["key"]], known)


def check_issuer_refs(p: Problems, docs: list[Doc]) -> None:
    """Each Certificate's Issuer is rendered, and each CA Issuer's Secret made."""
    issuers = named(docs, "Issuer")
    for name, certificate in named(docs, "Certificate").items():
        ref = certificate["spec"]["issuerRef"]
        if ref.get("kind", "Issuer") == "Issuer":
            p.check(ref["name"] in issuers, f"Certificate {name}", f"no Issuer {ref['name']}")
    for name, issuer in issuers.items():
        if "ca" in issuer["spec"]:
            secret = issuer["spec"]["ca"]["secretName"]
            check_ref(
                p, f"Issuer {name}", "Secret", secret, ["tls.crt", "tls.key"], hand_made_secrets()
            )


def check_account_refs(p: Problems, docs: list[Doc]) -> None:
    """Each pod's ServiceAccount is rendered (or the namespace's default), and so are each
    RoleBinding's Role and ServiceAccounts."""
    accounts = named(docs, "ServiceAccount")
    for name, workload in named(docs, "Deployment", "StatefulSet").items():
        account = pod_of(workload).get("serviceAccountName", "default")
        ok = account == "default" or account in accounts
        p.check(ok, f"{workload['kind']} {name}", f"the ServiceAccount {account} is not rendered")
    roles = named(docs, "Role")
    for name, binding in named(docs, "RoleBinding").items():
        where = f"RoleBinding {name}"
        ref = binding["roleRef"]
        if ref["kind"] == "Role":
            p.check(ref["name"] in roles, where, f"no Role {ref['name']}")
        for subject in binding.get("subjects", []):
            if subject["kind"] == "ServiceAccount":
                ok = subject["name"] in accounts and subject.get("namespace", "ling") == "ling"
                p.check(ok, where, f"the ServiceAccount {subject['name']} is not rendered")


def check_scrape_refs(p: Problems, docs: list[Doc]) -> None:
    """A pod annotated for Prometheus declares the port its annotation names."""
    for name, workload in named(docs, "Deployment", "StatefulSet").items():
        annotations = workload["spec"]["template"]["metadata"].get("annotations", {})
        if annotations.get(SCRAPE) != "true":
            continue
        where = f"{workload['kind']} {name}"
        port = str(annotations.get(SCRAPE_PORT, ""))
        ok = port.isdigit() and int(port) in container_ports(workload)
        p.check(ok, where, f"{SCRAPE_PORT}={port!r} is no containerPort of its pod")


def check_disruption_budget_refs(p: Problems, docs: list[Doc]) -> None:
    """A PodDisruptionBudget selects the pods of a rendered workload."""
    workloads = named(docs, "Deployment", "StatefulSet").values()
    for name, budget in named(docs, "PodDisruptionBudget").items():
        selector = budget.get("spec", {}).get("selector", {}).get("matchLabels", {})
        p.check(any(selects(selector, w) for w in workloads), f"PodDisruptionBudget {name}",
                f"selector {selector} matches no workload's pods")  # fmt: skip


def check_autoscaler_refs(p: Problems, docs: list[Doc]) -> None:
    """An autoscaler scales a rendered Deployment."""
    deployments = named(docs, "Deployment")
    for name, autoscaler in named(docs, "HorizontalPodAutoscaler").items():
        target = autoscaler["spec"].get("scaleTargetRef", {})
        ok = target.get("kind") == "Deployment" and target.get("name") in deployments
        p.check(
            ok, f"HorizontalPodAutoscaler {name}", "scaleTargetRef names no rendered Deployment"
        )


def reference_problems(docs: list[Doc]) -> list[str]:
    p = Problems()
    for check in (
        check_service_refs,
        check_stateful_set_refs,
        check_pod_refs,
        check_issuer_refs,
        check_account_refs,
        check_scrape_refs,
        check_autoscaler_refs,
        check_disruption_budget_refs,
    ):
        check(p, docs)
    return p.found


def render(directory: Path) -> list[Doc]:
    """``kubectl kustomize`` of a folder: what ``kubectl apply -k`` would send."""
    kubectl = shutil.which("kubectl")
    if kubectl is None:
        raise FileNotFoundError("kubectl is not installed: it renders the kustomization")
    output = subprocess.run(
        [kubectl, "kustomize", str(directory)], capture_output=True, text=True, timeout=60
    )
    if output.returncode != 0:
        raise ValueError(f"kubectl kustomize {directory}: {output.stderr.strip()}")
    return [d for d in yaml.safe_load_all(output.stdout) if d]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m ling_tools.manifests",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("directory", nargs="?", type=Path, default=DEPLOY / "k8s" / "base")
    args = parser.parse_args(argv)
    try:
        docs = render(args.directory)
    except (FileNotFoundError, ValueError) as exc:
        print(f"ling_tools.manifests: {exc}", file=sys.stderr)
        return 2
    problems = schema_problems(docs) + reference_problems(docs)
    for problem in problems:
        print(problem)
    print(f"{len(docs)} objects, {len(problems)} problems", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
