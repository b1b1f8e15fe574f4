"""The fleet of ``deploy/compose.yaml`` run with podman, as a pod on a loopback-only network.

Compose stays the one description of the fleet: this reads it (services, images, commands,
environment, volumes, health checks, ``depends_on``, ``init``, ``restart``) and runs each
service as a podman container. All of them join one network namespace made for the fleet
(``ip netns add <name>``), which has a loopback and nothing else: the services reach each
other at 127.0.0.1 under their Compose names (``--add-host``), on the ports Compose gives
them, and nothing outside the machine can reach them or be reached. A process on the host
joins them with ``ip netns exec <name> ...`` (or ``inside(name)``, for a thread). That is a
pod without podman's infra container: podman 4.3's pods cannot join a namespace of ours.

What Compose says and this does not: ``ports`` (nothing is published: the namespace has no
other interface to publish on) and ``build`` (``make images`` builds the images). Health
checks run when asked (``podman healthcheck run``; there is no systemd to time them), so
``depends_on: service_healthy`` is waited for here, and the timers are disabled.

Replicas: ``scale={"knowledge": 2}`` adds ``knowledge-2``, a second container of the service
with the host name ``knowledge-2`` and its gRPC and metrics ports moved by ``REPLICA_PORT_STEP``
(they share one loopback), for tests and trials of more than one replica behind the same bus.
Prometheus (Compose's ``prometheus``) scrapes the Compose host names, which are all 127.0.0.1
here, so its targets hold as they are; it does not scrape replicas.

  python -m ling_tools.pod up [--name ling] [--project-dir DIR] [--scale knowledge=2]
  python -m ling_tools.pod ps|down [--name ling]
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import re
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from graphlib import TopologicalSorter
from pathlib import Path
from typing import Any

import yaml  # type: ignore[import-untyped]

from ling.waiting import poll

ROOT = Path(__file__).resolve().parents[3]
COMPOSE = ROOT / "deploy" / "compose.yaml"
#: Podman's settings for this machine kind (runc, ulimits), unless CONTAINERS_CONF names others.
CONTAINERS_CONF = ROOT / "deploy" / "podman" / "containers.conf"
#: The label that marks every container and volume of a fleet with the fleet's name.
LABEL = "io.ling.fleet"
#: How far a replica's gRPC and metrics ports are from the first one's: knowledge 50052 and
#: 9452, knowledge-2 50152 and 9552.
REPLICA_PORT_STEP = 100
#: The images ``make images`` builds, for the services whose Compose image comes from a
#: registry (``${LING_ZENOH_IMAGE:-eclipse/zenoh:...}``).
LOCAL_IMAGES = {
    "LING_ZENOH_IMAGE": "localhost/ling/zenohd:dev",
    "LING_REDIS_IMAGE": "localhost/ling/redis:dev",
}
#: How long a container may be seen not running, while waiting for it, before it counts as
#: stopped for good (podman restarts a crashed one within a second or two).
STOPPED_FOR = 10.0
_CLONE_NEWNET = 0x40000000
_VARIABLE = re.compile(r"\$\$|\$\{(\w+)(?:(:?[-?])([^}]*))?\}")


class PodError(RuntimeError):
    """A podman or ip command failed, or a container did not become healthy: what and why."""


def podman(
    *args: str, check: bool = True, timeout: float = 600
) -> subprocess.CompletedProcess[str]:
    """One podman command; its error output becomes the PodError's message."""
    env = {"CONTAINERS_CONF": str(CONTAINERS_CONF), **os.environ}
    return _run(["podman", *args], check, timeout, env)


def _run(
    argv: list[str], check: bool, timeout: float, env: Mapping[str, str] | None = None
) -> subprocess.CompletedProcess[str]:
    done = subprocess.run(argv, capture_output=True, text=True, timeout=timeout, env=env)
    if check and done.returncode != 0:
        raise PodError(f"{' '.join(argv[:3])} ...: exit {done.returncode}: {done.stderr.strip()}")
    return done


def interpolate(text: str, env: Mapping[str, str]) -> str:
    """Compose's ``${NAME}``, ``${NAME:-default}``, ``${NAME-default}``, ``${NAME:?error}``,
    ``${NAME?error}`` and ``$$``; a ValueError with the error when a required one is unset."""

    def value(match: re.Match[str]) -> str:
        if match.group(0) == "$$":
            return "$"
        name, operator, word = match.groups()
        found = env.get(name)
        missing = found is None or (found == "" and operator and operator.startswith(":"))
        if operator and operator.endswith("?") and missing:
            raise ValueError(f"{name} must be set: {word or 'required by the Compose file'}")
        if operator and operator.endswith("-") and missing:
            return word
        return found or ""

    return _VARIABLE.sub(value, text)


def environment() -> dict[str, str]:
    """This process's environment, with the local router and Redis images where it names no
    others (make images builds them)."""
    return {**LOCAL_IMAGES, **os.environ}


@dataclass(frozen=True)
class Container:
    """One container of the fleet: a Compose service, or a replica of one."""

    name: str
    service: str
    host: str
    image: str
    options: tuple[str, ...]
    command: tuple[str, ...]
    depends: Mapping[str, str] = field(default_factory=dict)


def _health_options(spec: Mapping[str, Any] | None) -> list[str]:
    """Compose's health check as podman's options; its timer off (there is no systemd)."""
    if not spec:
        return ["--health-interval=disable"]  # the image's own check, run when asked
    test = spec["test"]
    if isinstance(test, str):
        cmd = test
    elif test[0] == "CMD-SHELL":
        cmd = test[1]
    else:  # ["CMD", arg, ...]
        cmd = json.dumps(test[1:])
    options = [f"--health-cmd={cmd}", "--health-interval=disable"]
    for key in ("timeout", "retries", "start_period"):
        if key in spec:
            options.append(f"--health-{key.replace('_', '-')}={spec[key]}")
    return options


@dataclass
class PodFleet:
    """The containers of one fleet, in the network namespace of the same name."""

    name: str
    containers: list[Container]
    volumes: list[str]

    @classmethod
    def from_compose(
        cls,
        name: str = "ling",
        compose: Path = COMPOSE,
        project_dir: Path | None = None,
        scale: Mapping[str, int] | None = None,
        env: Mapping[str, str] | None = None,
    ) -> PodFleet:
        """The fleet of a Compose file. Relative host paths are taken from ``project_dir``
        (default: the file's folder), as ``docker compose --project-directory`` does; ``env``
        fills ``${...}`` (default: this process's environment)."""
        spec = yaml.safe_load(interpolate(compose.read_text(), os.environ if env is None else env))
        base = (project_dir or compose.parent).resolve()
        services: dict[str, Any] = spec["services"]
        hosts = [n for s, n in _replica_names(services, scale or {})]
        containers = []
        for service, replica in _replica_names(services, scale or {}):
            containers.append(_container(name, service, replica, services[service], base, hosts))
        volumes = [f"{name}_{volume}" for volume in spec.get("volumes") or {}]
        return cls(name, containers, volumes)

    # --- running ---------------------------------------------------------------------------

    def up(self, timeout: float = 300) -> None:
        """Make the namespace and volumes, start every container once what it depends on is
        up (healthy, where Compose asks for it), then wait until every one is healthy."""
        _run(["ip", "netns", "add", self.name], True, 30)
        _run(["ip", "-n", self.name, "link", "set", "lo", "up"], True, 30)
        for volume in self.volumes:
            podman("volume", "create", "--label", f"{LABEL}={self.name}", volume)
        for container in self.in_order():
            for service, condition in container.depends.items():
                for dependency in self.of(service):
                    if condition == "service_healthy":
                        self.wait_healthy(dependency.name, timeout)
            self.run(container)
        for container in self.containers:
            self.wait_healthy(container.name, timeout)

    def run(self, container: Container) -> None:
        podman("run", "--detach", *container.options, container.image, *container.command)

    def in_order(self) -> list[Container]:
        graph = {c.name: [d.name for s in c.depends for d in self.of(s)] for c in self.containers}
        order = list(TopologicalSorter(graph).static_order())
        return sorted(self.containers, key=lambda c: order.index(c.name))

    def of(self, service: str) -> list[Container]:
        """The containers of a Compose service: the service itself and its replicas."""
        return [c for c in self.containers if c.service == service]

    def container(self, host: str) -> Container:
        """The container with this host name (``learner``, ``knowledge-2``)."""
        return next(c for c in self.containers if c.host == host)

    def state(self, name: str) -> str:
        done = podman("inspect", "--format", "{{.State.Status}}", name, check=False)
        return done.stdout.strip() if done.returncode == 0 else "missing"

    def healthy(self, name: str, timeout: float = 60) -> bool:
        """Whether the container's health check passes now (one run of it)."""
        try:
            done = podman("healthcheck", "run", name, check=False, timeout=timeout)
        except subprocess.TimeoutExpired:
            return False
        return done.returncode == 0

    def wait_healthy(self, name: str, timeout: float = 300) -> None:
        """Until the container's health check passes; a PodError with its last log lines when
        the time is up, or when it has not been running for ``STOPPED_FOR`` seconds (a
        crashed container that its restart policy brings back is waited for)."""
        seen_running = time.monotonic()

        def attempt(left: float) -> bool | None:
            nonlocal seen_running
            if self.healthy(name, timeout=max(1.0, left)):
                return True
            if self.state(name) == "running":
                seen_running = time.monotonic()
            elif time.monotonic() - seen_running > STOPPED_FOR:
                raise self._unhealthy(name, f"not running for {STOPPED_FOR:.0f} s")
            return None

        if poll(attempt, timeout, interval=1) is None:
            raise self._unhealthy(name, f"not healthy after {timeout:.0f} s")

    def _unhealthy(self, name: str, why: str) -> PodError:
        tail = podman("logs", "--tail", "30", name, check=False)
        return PodError(f"{name} is {why} ({self.state(name)}): {tail.stdout}{tail.stderr}")

    def down(self) -> None:
        """Remove every container (with the anonymous volumes of its image's VOLUMEs), volume
        and the namespace of the fleet: whatever of it exists."""
        podman("rm", "--force", "--ignore", "--volumes", "--time", "5", *self.names(), check=False)
        for volume in self.volumes:
            podman("volume", "rm", "--force", volume, check=False)
        if Path("/run/netns", self.name).exists():
            _run(["ip", "netns", "del", self.name], True, 30)

    def names(self) -> list[str]:
        return [c.name for c in self.containers]

    def leftovers(self) -> list[str]:
        """What of the fleet is still on the machine: containers, volumes, the namespace."""
        label = f"label={LABEL}={self.name}"
        found = podman("ps", "--all", "--filter", label, "--format", "{{.Names}}").stdout.split()
        found += podman("volume", "ls", "--filter", label, "--format", "{{.Name}}").stdout.split()
        if Path("/run/netns", self.name).exists():
            found.append(f"netns {self.name}")
        return found


def machine_state() -> set[str]:
    """Every podman volume (anonymous ones too: an image's VOLUME makes one per container)
    and every firewall rule of podman's (netavark makes some for its own networks) on this
    machine: what a run compares before and after to see that it left nothing."""
    volumes = podman("volume", "ls", "--quiet").stdout.split()
    return {f"volume {v}" for v in volumes} | set(firewall_rules())


def firewall_rules() -> list[str]:
    """Podman's (netavark's) firewall tables and chains on this machine, where iptables or
    nftables is installed to hold any."""
    found = []
    for argv in (["iptables-save"], ["ip6tables-save"], ["nft", "list", "tables"]):
        if shutil.which(argv[0]):
            rules = _run(argv, False, 30).stdout
            found += [line for line in rules.splitlines() if "netavark" in line.lower()]
    return found


def _replica_names(
    services: Mapping[str, Any], scale: Mapping[str, int]
) -> Iterator[tuple[str, str]]:
    unknown = set(scale) - set(services)
    if unknown:
        raise ValueError(f"no such service to scale: {', '.join(sorted(unknown))}")
    for service in services:
        for n in range(1, scale.get(service, 1) + 1):
            yield service, service if n == 1 else f"{service}-{n}"


def _container(
    fleet: str, service: str, host: str, spec: Mapping[str, Any], base: Path, hosts: list[str]
) -> Container:
    name = f"{fleet}-{host}"
    env = {k: str(v) for k, v in (spec.get("environment") or {}).items()}
    replica = int(host.rsplit("-", 1)[1]) if host != service else 1
    if replica > 1:  # the ports Compose publishes are the container's own ports
        step = REPLICA_PORT_STEP * (replica - 1)
        (port,) = {int(str(p).rsplit(":", 1)[1]) for p in spec.get("ports", [])}
        env["LING_GRPC_ADDRESS"] = f"0.0.0.0:{port + step}"
        metrics = env.get("LING_METRICS_ADDRESS", "off")
        if metrics != "off":
            listen, _, metrics_port = metrics.rpartition(":")
            env["LING_METRICS_ADDRESS"] = f"{listen}:{int(metrics_port) + step}"
    options = [
        f"--name={name}",
        f"--hostname={host}",
        f"--network=ns:/run/netns/{fleet}",
        f"--label={LABEL}={fleet}",
        *(f"--add-host={h}:127.0.0.1" for h in hosts),
        *(f"--env={k}={v}" for k, v in env.items()),
        *(f"--volume={_volume(v, fleet, base)}" for v in spec.get("volumes", [])),
    ]
    if spec.get("init"):
        options.append("--init")
    if spec.get("restart"):
        options.append(f"--restart={spec['restart']}")
    depends = spec.get("depends_on") or {}
    if isinstance(depends, list):
        depends = {d: {"condition": "service_started"} for d in depends}
    return Container(
        name=name,
        service=service,
        host=host,
        image=spec["image"],
        options=(*options, *_health_options(spec.get("healthcheck"))),
        command=tuple(str(a) for a in spec.get("command", [])),
        depends={d: c.get("condition", "service_started") for d, c in depends.items()},
    )


def _volume(spec: str, fleet: str, base: Path) -> str:
    source, _, rest = spec.partition(":")
    if source.startswith((".", "/")):
        return f"{(base / source).resolve()}:{rest}"
    return f"{fleet}_{source}:{rest}"


@contextmanager
def inside(name: str) -> Iterator[None]:
    """The calling thread in the fleet's network namespace (threads it starts inherit it), so
    that its sockets reach the services at 127.0.0.1; back in its own one afterwards."""
    libc = ctypes.CDLL(None, use_errno=True)
    with open("/proc/thread-self/ns/net") as own, open(f"/run/netns/{name}") as fleet:
        if libc.setns(fleet.fileno(), _CLONE_NEWNET) != 0:
            raise PodError(
                f"cannot enter the network namespace {name}: {os.strerror(ctypes.get_errno())}"
            )
        try:
            yield
        finally:
            libc.setns(own.fileno(), _CLONE_NEWNET)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m ling_tools.pod",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("action", choices=("up", "ps", "down"))
    parser.add_argument(
        "--name", default="ling", help="the fleet's name: containers <name>-<service>"
    )
    parser.add_argument("--compose", type=Path, default=COMPOSE, help="default deploy/compose.yaml")
    parser.add_argument(
        "--project-dir", type=Path, help="base of relative paths (default: the file's folder)"
    )
    parser.add_argument(
        "--scale", action="append", default=[], metavar="SERVICE=N", help="replicas of a service"
    )
    parser.add_argument("--timeout", type=float, default=300, help="seconds to become healthy")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    scale = {s: int(n) for s, _, n in (item.partition("=") for item in args.scale)}
    try:
        fleet = PodFleet.from_compose(
            args.name, args.compose, args.project_dir, scale, environment()
        )
        if args.action == "up":
            try:
                fleet.up(args.timeout)
            except (PodError, subprocess.TimeoutExpired):
                fleet.down()  # all or nothing: no half-started fleet left behind
                raise
            healthy = f"{len(fleet.containers)} containers healthy"
            print(f"{healthy}; reach them with: ip netns exec {fleet.name} COMMAND")
        elif args.action == "down":
            fleet.down()
        else:
            for container in fleet.containers:
                print(f"{container.name}\t{fleet.state(container.name)}")
    except (PodError, ValueError, OSError, subprocess.TimeoutExpired) as exc:
        print(f"ling_tools.pod: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
