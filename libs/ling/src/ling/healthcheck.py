"""``python -m ling.healthcheck``: is a service up? For container health checks and operators.

    python -m ling.healthcheck grpc ADDRESS [SERVICE] [--timeout S]
        asks grpc.health.v1 at ADDRESS (host:port) about SERVICE ("" = the whole server):
        up when the answer is SERVING. It shows the certificate of LING_PROBE_IDENTITY
        (default operator; in a service's container, the service's own) from LING_PKI_DIR, or
        LING_TLS_CA/CERT/KEY; plaintext with LING_INSECURE=true.
    python -m ling.healthcheck alive SERVICE/INSTANCE [--timeout S]
        listens on the bus for the liveliness token ling/v1/alive/SERVICE/INSTANCE, for
        instance robot-adapter/kuri-1: up when it is heard. The bus is joined as the services
        join it (``LING_ZENOH_*``, ``ling.settings.BusConfig``), with the same certificate as
        above (the router's access control lets an identity hear its own token, an operator
        every token); in a deployment that is client mode towards the router the instance
        itself is connected to.

Exit status 0 when up; 1 otherwise (down, unreachable, timed out, bad arguments or settings),
with a one-line reason on stderr. ``--timeout`` (seconds, default 2) bounds the question, not
the time to join the bus.
"""

from __future__ import annotations

import argparse
import sys
import threading
from typing import NoReturn

import grpc
import zenoh
from pydantic import Field

from ling.bus import alive_key, open_session
from ling.limits import check_id
from ling.security.pki import Credentials
from ling.security.transport import channel_credentials
from ling.settings import SecureSettings, load

DEFAULT_TIMEOUT = 2.0


def _channel(address: str, credentials: Credentials | None) -> grpc.Channel:
    # A health check talks to the service directly, never through an HTTP proxy of the host.
    options = [("grpc.enable_http_proxy", 0)]
    if credentials is None:
        return grpc.insecure_channel(address, options=options)
    return grpc.secure_channel(address, channel_credentials(credentials), options=options)


def grpc_problem(
    address: str,
    service: str = "",
    timeout: float = DEFAULT_TIMEOUT,
    credentials: Credentials | None = None,
) -> str | None:
    """None when grpc.health.v1 at ``address`` says ``service`` is SERVING, else why not;
    over mutual TLS with ``credentials`` (any fleet certificate may ask), else plaintext."""
    from grpc_health.v1 import health_pb2, health_pb2_grpc

    with _channel(address, credentials) as channel:
        try:
            response = health_pb2_grpc.HealthStub(channel).Check(
                health_pb2.HealthCheckRequest(service=service), timeout=timeout
            )
        except grpc.RpcError as exc:
            code = exc.code() if isinstance(exc, grpc.Call) else None
            details = exc.details() if isinstance(exc, grpc.Call) else str(exc)
            if code == grpc.StatusCode.NOT_FOUND:
                return f"{address} does not know the service {service!r}"
            name = code.name if code is not None else "error"
            return f"{address}: {name}: {details}"
    if response.status == health_pb2.HealthCheckResponse.SERVING:
        return None
    status = health_pb2.HealthCheckResponse.ServingStatus.Name(response.status)
    return f"{address} says {service or 'the server'} is {status}"


def grpc_serving(
    address: str,
    service: str = "",
    timeout: float = DEFAULT_TIMEOUT,
    credentials: Credentials | None = None,
) -> bool:
    """Whether grpc.health.v1 at ``address`` says ``service`` ("" = the server) is SERVING."""
    return grpc_problem(address, service, timeout, credentials) is None


class ProbeSettings(SecureSettings):
    """The credentials of a health check: those of the identity it is run as."""

    probe_identity: str = Field(
        default="operator",
        description="whose certificate a health check shows: the service's own in its container",
    )

    @property
    def identity(self) -> str:
        return self.probe_identity


class Alive:
    """Whether a liveliness token matches a key expression, heard rather than asked for: a
    liveliness subscriber with history hears the tokens there now and those declared later,
    also those that reach a session opened a moment ago only once it is routed."""

    def __init__(self, session: zenoh.Session, key: str) -> None:
        self._present: set[str] = set()
        self._lock = threading.Lock()
        self._changed = threading.Condition(self._lock)
        self._subscriber = session.liveliness().declare_subscriber(key, self._heard, history=True)

    def _heard(self, sample: zenoh.Sample) -> None:  # a Zenoh callback: it must not block
        with self._changed:
            if sample.kind == zenoh.SampleKind.PUT:
                self._present.add(str(sample.key_expr))
            else:
                self._present.discard(str(sample.key_expr))
            self._changed.notify_all()

    def tokens(self) -> list[str]:
        """The keys of the tokens alive now, sorted."""
        with self._lock:
            return sorted(self._present)

    def wait(self, timeout: float, key: str | None = None) -> bool:
        """Whether a token (the one of ``key``, when given) is alive within ``timeout`` s."""

        def heard() -> bool:
            return key in self._present if key is not None else bool(self._present)

        with self._changed:
            return self._changed.wait_for(heard, timeout)

    def close(self) -> None:
        self._subscriber.undeclare()


def alive(session: zenoh.Session, key: str, timeout: float = DEFAULT_TIMEOUT) -> bool:
    """Whether a liveliness token matches the key expression ``key`` within ``timeout`` s."""
    watch = Alive(session, key)
    try:
        return watch.wait(timeout)
    finally:
        watch.close()


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        # Exit status 2 is reserved in Docker's HEALTHCHECK: bad usage is "not healthy" too.
        self.exit(1, f"{self.prog}: {message}\n")


def _parser() -> argparse.ArgumentParser:
    doc = __doc__ or ""
    parser = _Parser(
        prog="python -m ling.healthcheck",
        description=doc.split("\n\n", 1)[0],
        epilog=doc.split("\n\n", 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    commands = parser.add_subparsers(dest="command", required=True)
    grpc_command = commands.add_parser("grpc", help="grpc.health.v1 says SERVING")
    grpc_command.add_argument("address", help="host:port")
    grpc_command.add_argument("service", nargs="?", default="", help='default "" (the server)')
    alive_command = commands.add_parser("alive", help="the liveliness token exists")
    alive_command.add_argument("instance", metavar="SERVICE/INSTANCE", help="robot-adapter/kuri-1")
    for command in (grpc_command, alive_command):
        command.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT, help="seconds")
    return parser


def _alive_problem(instance: str, timeout: float, probe: ProbeSettings) -> str | None:
    service, _, name = instance.partition("/")
    if not service or not name or "/" in name:
        raise ValueError(f"expected SERVICE/INSTANCE, not {instance!r}")
    check_id(service)
    key = alive_key(service, name)
    with open_session(probe.zenoh, probe.credentials) as session:
        if alive(session, key, timeout):
            return None
    return f"no liveliness token {key} within {timeout} s"


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        probe = load(ProbeSettings)
        if args.command == "grpc":
            problem = grpc_problem(args.address, args.service, args.timeout, probe.credentials)
        else:
            problem = _alive_problem(args.instance, args.timeout, probe)
    except (ValueError, zenoh.ZError, OSError) as exc:
        problem = str(exc)
    if problem is None:
        return 0
    print(f"unhealthy: {' '.join(problem.split())}", file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(main())
