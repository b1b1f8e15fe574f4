"""Run a whole fleet on one machine: every service as its own process (``ling up``, the demo,
the end-to-end tests).

The launcher holds the Zenoh router itself (a Python session in router mode: no zenohd needed,
docs/design.md, Conventions); services join it as its clients, so that no service listens on
the bus and everything passes the router: over mutual TLS with the access control of the
plan's roster (``ling.security.acl``), or plain TCP open to all when insecure. A plan with a
``mesh`` adds routers, each a process of its own (``python -m ling.router``, as zenohd would
be) meshed with the others, and spreads the services over them: a service that loses its
router moves to the next. The fleet runs secure unless the plan says insecure: ``prepare``
makes a development CA, a certificate per identity and the token key in ``<var>/pki`` on first
run (docs/security.md), and the mesh's routers' configs. Each process gets
the same environment variables a container would (docs/deploy.md), its output in
``<logs>/<name>.log``. A service counts as up when its gRPC health says SERVING, or, for a
robot, when the liveliness subscriber declared before it started hears its token (once the
token of a process before it, killed a moment ago, has gone from the bus); a process
that exits while starting fails the start with the end of its log.
``stop()`` sends SIGTERM to all, newest first, and kills what has not stopped in time.

The children are supervised: each runs in a process group of its own (a Ctrl-C in the terminal
reaches the launcher only, which stops them in order; ``stop`` signals the whole group) and
dies with the launcher even when it is killed (``ling_tools.supervised``: Linux's parent-death
signal). ``FleetPlan.claim`` makes a fleet the only one on its var directory (a lock held
while it runs, ``ling.ownership``) and checks that every port it listens on is free, before
anything starts: two fleets on one store or one port would each answer for the other.
"""

from __future__ import annotations

import contextlib
import json
import os
import random
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

from ling.bus import alive_key
from ling.healthcheck import Alive, grpc_serving
from ling.limits import check_id
from ling.ownership import InUse, Ownership
from ling.security import acl, pki, principal, tokens
from ling.waiting import poll
from ling_client import ChannelSettings, addresses

DEFAULT_ZENOH = "tls/127.0.0.1:7447"
INSECURE_ZENOH = "tcp/127.0.0.1:7447"  # where an insecure fleet's router listens
SERVICES = tuple(sorted(principal.SERVICES))
ROUTER = pki.ROUTER
OPERATOR = pki.OPERATOR  # the identity of this machine's `ling`, the launcher and the demo
DEFAULT_PORTS = addresses.PORTS
FLEET_LOCK = "fleet.lock"  # in the var directory, held by the fleet's launcher while it runs
# Where the launcher puts state unless the environment says otherwise (as for a container).
OVERRIDABLE = (
    "LING_TRANSLATOR_CHECKPOINT",
    "LING_TRANSLATOR_MODELS",
    "LING_KNOWLEDGE_DB",
    "LING_LEARNER_DB",
)
SUPERVISED = "ling_tools.supervised"  # runs a service so that it dies with the launcher
FORGET_S = 15.0  # how long a dead robot's token may stay on the bus (longer than a link's lease)


class LaunchError(RuntimeError):
    pass


@dataclass(frozen=True)
class Service:
    name: str  # "translator", "robot-adapter/kuri-1"
    module: str  # run as ``python -m module``
    environ: Mapping[str, str]
    grpc: str | None = None  # address whose health says the service is up
    alive: str | None = None  # liveliness key that says the service is up
    args: Sequence[str] = ()  # after the module's name: a router's ``-c FILE``
    router: bool = False  # a router of the mesh: up once the launcher's router has met it

    @property
    def log_name(self) -> str:
        return self.name.replace("/", "-") + ".log"


@dataclass(frozen=True)
class FleetPlan:
    """What ``ling up`` starts; every field has the embedded default of one machine."""

    var: Path = Path("var")
    zenoh: str = DEFAULT_ZENOH
    ports: Mapping[str, int] = field(default_factory=lambda: dict(DEFAULT_PORTS))
    robots: Sequence[str] = ("kuri-1", "kuri-2")
    environment: str = "living_room"
    body: str = "pybullet"
    extra: Mapping[str, Mapping[str, str]] = field(default_factory=dict)  # per module
    insecure: bool = False  # plaintext and unauthenticated: an explicit choice, never a default
    fleet: str = "home"
    #: Robots the router and the PKI know that the plan does not start (one a test starts).
    visitors: Sequence[str] = ()
    #: Endpoints of further routers, each a process meshed with the launcher's router.
    mesh: Sequence[str] = ()

    @property
    def routers(self) -> list[str]:
        """The bus's routers' endpoints: the launcher's own first, then the mesh's."""
        return [self.zenoh, *self.mesh]

    def address(self, service: str) -> str:
        return f"127.0.0.1:{self.ports[service]}"

    @property
    def pki_dir(self) -> Path:
        return (self.var / "pki").resolve()

    def identities(self) -> list[str]:
        """Every certificate the fleet needs: services, robots, the router, the operator."""
        robots = [pki.robot_identity(robot) for robot in (*self.robots, *self.visitors)]
        return [*SERVICES, *robots, ROUTER, OPERATOR]

    def claim(self) -> Ownership:
        """The var directory for this process's fleet, held until released or the process ends,
        once no other fleet holds it and nothing listens on the plan's ports; else LaunchError
        naming what is in use."""
        try:
            held = Ownership(self.var / FLEET_LOCK, "ling up")
        except InUse as exc:
            raise LaunchError(
                f"{self.var} is in use by a running fleet: its launcher is {exc.holder}"
            ) from None
        listens = [(f"{name}'s gRPC", self.address(name)) for name in sorted(self.ports)]
        listens += [("a Zenoh router", address_of(router)) for router in self.routers]
        for what, address in listens:
            if not bindable(address):
                held.release()
                raise LaunchError(
                    f"{address} ({what}) is in use: another fleet or program listens there"
                )
        return held

    def prepare(self) -> list[str]:
        """What the fleet needs on disk before it starts: the development CA, certificates and
        token key, made where missing (first run), and the mesh's routers' config files; the
        names issued now (none when insecure)."""
        issued: list[str] = []
        if not self.insecure:
            issued = pki.ensure(self.pki_dir, self.identities())
            tokens.ensure_signing_key(self.pki_dir)
        for endpoint in self.mesh:
            path = self.router_file(endpoint)
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(self.router_config(endpoint), indent=2))
        return issued

    def router_config(self, endpoint: str) -> dict[str, object]:
        """The Zenoh config of the plan's router on ``endpoint``: meshed with the others, with
        the router's certificate and the roster's access control (what ``python -m
        ling.security.acl`` writes for zenohd), or plain TCP when the plan is insecure."""
        others = [router for router in self.routers if router != endpoint]
        if not self.insecure:
            credentials = pki.credentials(self.pki_dir, ROUTER)
            return acl.router_config(self.roster(), (endpoint,), credentials, others)
        config: dict[str, object] = {
            "mode": "router",
            "listen": {"endpoints": [endpoint]},
            "scouting": {"multicast": {"enabled": False}},
        }
        if others:
            config["connect"] = {"endpoints": others}
        return config

    def router_file(self, endpoint: str) -> Path:
        """Where ``prepare`` writes the config of the mesh's router on ``endpoint``."""
        port = address_of(endpoint).rsplit(":", 1)[-1]
        return (self.var / "routers" / f"router-{port}.json5").resolve()

    def token(self, trainer: str, admin: bool = False) -> str:
        """A token for ``trainer`` of the plan's fleet, signed with the development key."""
        role = "admin" if admin else "trainer"
        return tokens.issue_token(self.pki_dir / tokens.PRIVATE_KEY, trainer, self.fleet, role)

    def credentials(self) -> pki.Credentials | None:
        """The operator's credentials (the launcher's and the demo's calls); None if insecure."""
        return None if self.insecure else pki.credentials(self.pki_dir, OPERATOR)

    def roster(self) -> acl.Roster:
        """Whom the router lets in: the plan's robots and visitors, its services, the
        operator."""
        return acl.Roster((*self.robots, *self.visitors), (OPERATOR,))

    def channel(self, trainer: str | None = None) -> ChannelSettings:
        """How the operator calls the services: as ``trainer`` when given."""
        token = self.token(trainer) if trainer is not None and not self.insecure else None
        return ChannelSettings.secured(self.credentials(), token)

    def services(self) -> list[Service]:
        """In start order: the mesh's routers, the stores and the translator, the robots, then
        the learner."""
        for robot in self.robots:
            check_id(robot)
        bus = {"LING_ZENOH_MODE": "client"}
        if self.insecure:
            bus["LING_INSECURE"] = "true"
        else:
            bus["LING_PKI_DIR"] = str(self.pki_dir)
        joined = 0

        def env(module: str, own: Mapping[str, str]) -> dict[str, str]:
            """``module``'s environment; its bus the routers in turn from the next one (a
            service joins the first that answers)."""
            nonlocal joined
            turn = joined % len(self.routers)
            joined += 1
            connect = ",".join(self.routers[turn:] + self.routers[:turn])
            given = {k: os.environ[k] for k in OVERRIDABLE if k in own and k in os.environ}
            return {
                **bus,
                "LING_ZENOH_CONNECT": connect,
                **own,
                **given,
                **self.extra.get(module, {}),
            }

        var = self.var.resolve()
        services = [
            Service(
                f"router-{index}",
                "ling.router",
                {},
                args=("-c", str(self.router_file(endpoint))),
                router=True,
            )
            for index, endpoint in enumerate(self.mesh, start=2)
        ]
        services += [
            Service(
                "knowledge",
                "knowledge",
                env(
                    "knowledge",
                    {
                        "LING_GRPC_ADDRESS": self.address("knowledge"),
                        "LING_KNOWLEDGE_DB": str(var / "knowledge" / "knowledge.db"),
                    },
                ),
                grpc=self.address("knowledge"),
            ),
            Service(
                "translator",
                "translator",
                env(
                    "translator",
                    {
                        "LING_GRPC_ADDRESS": self.address("translator"),
                        "LING_KNOWLEDGE_ADDRESS": self.address("knowledge"),
                        "LING_TRANSLATOR_CHECKPOINT": str(var / "translator" / "model.pt"),
                        "LING_TRANSLATOR_MODELS": str(var / "translator" / "learned"),
                    },
                ),
                grpc=self.address("translator"),
            ),
        ]
        services += [
            Service(
                f"robot-adapter/{robot}",
                "robot_adapter",
                env(
                    "robot_adapter",
                    {
                        "LING_ROBOT_ID": robot,
                        "LING_FLEET": self.fleet,
                        "LING_ENVIRONMENT": self.environment,
                        "LING_ROBOT_BODY": self.body,
                    },
                ),
                alive=alive_key("robot-adapter", robot),
            )
            for robot in self.robots
        ]
        services.append(
            Service(
                "learner",
                "learner",
                env(
                    "learner",
                    {
                        "LING_GRPC_ADDRESS": self.address("learner"),
                        "LING_TRANSLATOR_ADDRESS": self.address("translator"),
                        "LING_KNOWLEDGE_ADDRESS": self.address("knowledge"),
                        "LING_LEARNER_DB": str(var / "learner" / "sessions.db"),
                        "LING_FLEET": self.fleet,
                    },
                ),
                grpc=self.address("learner"),
            )
        )
        return services


def router(plan: FleetPlan) -> zenoh.Session:
    """The fleet's Zenoh router, in this process, listening on the plan's endpoint
    (``FleetPlan.router_config``)."""
    return zenoh.open(zenoh.Config.from_json5(json.dumps(plan.router_config(plan.zenoh))))


@dataclass
class _Running:
    service: Service
    process: subprocess.Popen[bytes]
    log: Path


class Launcher:
    def __init__(
        self, logs: Path, session: zenoh.Session, credentials: pki.Credentials | None = None
    ) -> None:
        logs.mkdir(parents=True, exist_ok=True)
        self.logs = logs
        self.session = session
        self.credentials = credentials  # shown to the services' health checks
        self.running: list[_Running] = []

    def start(
        self,
        service: Service,
        timeout: float = 120.0,
        progress: Callable[[str], None] | None = None,
    ) -> None:
        """Start one service and wait until it is up; ``progress`` hears its latest log line
        every few seconds while it starts (the translator may train its model first)."""
        if any(r.service.name == service.name and r.process.poll() is None for r in self.running):
            raise LaunchError(f"{service.name} is running already")
        self.running = [r for r in self.running if r.service.name != service.name]
        log = self.logs / service.log_name
        heard = None
        met = set(self._routers())
        if service.alive is not None:
            self._forgotten(service.name, service.alive)
            heard = Alive(self.session, service.alive)
        try:
            with log.open("ab") as out:  # a restarted service's log goes on
                process = subprocess.Popen(
                    [
                        sys.executable,
                        "-m",
                        SUPERVISED,
                        str(os.getpid()),
                        service.module,
                        *service.args,
                    ],
                    env={**os.environ, **service.environ},
                    stdout=out,
                    stderr=subprocess.STDOUT,
                    start_new_session=True,  # a group of its own: Ctrl-C reaches the launcher
                )
            self.running.append(_Running(service, process, log))
            told = time.monotonic()

            def up(_: float) -> bool | None:
                nonlocal told
                if process.poll() is not None:
                    raise LaunchError(
                        f"{service.name} exited with {process.returncode} while starting:\n"
                        + tail(log)
                    )
                if progress is not None and time.monotonic() - told > 5:
                    told = time.monotonic()
                    last = tail(log, 1).strip()
                    if last:
                        progress(f"{service.name}: {last}")
                if heard is not None:
                    serving = heard.wait(0.1)
                elif service.router:
                    serving = bool(set(self._routers()) - met)
                else:
                    serving = service.grpc is None or grpc_serving(
                        service.grpc, timeout=0.5, credentials=self.credentials
                    )
                return True if serving else None

            if poll(up, timeout) is None:
                raise LaunchError(f"{service.name} not up within {timeout:g} s:\n" + tail(log))
        finally:
            if heard is not None:
                heard.close()

    def _routers(self) -> list[str]:
        """The routers the launcher's router is linked to now."""
        return [str(zid) for zid in self.session.info.routers_zid()]

    def _forgotten(self, name: str, key: str, timeout: float = FORGET_S) -> None:
        """Wait until the bus has no token of ``key``: a process killed a moment ago leaves
        its token until the router sees the link closed, and that token would count the new
        process as up before it is. LaunchError if one stays (another process holds it)."""

        def gone(left: float) -> bool | None:
            replies = self.session.liveliness().get(key, timeout=max(0.1, min(left, 1.0)))
            return True if not any(reply.ok is not None for reply in replies) else None

        if poll(gone, timeout, interval=0.2) is None:
            raise LaunchError(f"{name}: {key} is alive on the bus already, held by another process")

    def stop(self, timeout: float = 20.0) -> dict[str, int]:
        """Stop every process, newest first; their exit codes by name (-9: killed)."""
        codes: dict[str, int] = {}
        for running in reversed(self.running):
            process = running.process
            if process.poll() is None:
                signal_group(process, signal.SIGTERM)
                try:
                    process.wait(timeout=timeout)
                except subprocess.TimeoutExpired:
                    signal_group(process, signal.SIGKILL)
                    process.wait()
            codes[running.service.name] = process.returncode
        self.running.clear()
        return codes

    def process(self, name: str) -> subprocess.Popen[bytes]:
        for running in self.running:
            if running.service.name == name:
                return running.process
        raise KeyError(name)


def address_of(endpoint: str) -> str:
    """``host:port`` of a Zenoh endpoint (``tls/host:port#options``)."""
    return endpoint.split("/", 1)[-1].split("#")[0]


def signal_group(process: subprocess.Popen[bytes], signum: int) -> None:
    """``signum`` to the process group of a child the launcher started (it leads its own)."""
    with contextlib.suppress(ProcessLookupError):  # the whole group has gone already
        os.killpg(process.pid, signum)


def bindable(address: str) -> bool:
    """Whether a server could listen on ``host:port`` now (a port in TIME_WAIT counts as free,
    as it does for the services)."""
    host, _, port = address.rpartition(":")
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host.strip("[]"), int(port)))
        except OSError:
            return False
    return True


EPHEMERAL_RANGE = Path("/proc/sys/net/ipv4/ip_local_port_range")
LOWEST_PICKED = 10000  # free_port stays above the registered services' usual ports


def free_port() -> int:
    """A TCP port on loopback that nobody listens on now, picked below the kernel's ephemeral
    range: a port the kernel hands out itself (to a connection's own end, or to a metrics
    server bound to port 0) could be taken between picking it and a service listening on it,
    and a fleet starts its services seconds after its ports are picked."""
    try:
        ephemeral_low = int(EPHEMERAL_RANGE.read_text().split()[0])
    except (OSError, ValueError, IndexError):
        ephemeral_low = 0
    if ephemeral_low - LOWEST_PICKED >= 1000:
        pick = random.SystemRandom()
        for _ in range(100):
            port = pick.randrange(LOWEST_PICKED, ephemeral_low)
            if bindable(f"127.0.0.1:{port}"):
                return port
    with socket.socket() as s:  # no room below the range: let the kernel choose
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def tail(path: Path, lines: int = 20) -> str:
    try:
        text = path.read_text(errors="replace")
    except OSError:
        return ""
    return "\n".join(text.splitlines()[-lines:])
