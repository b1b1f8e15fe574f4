"""``run``: what every service's ``__main__`` does, one way.

settings (``--help``; exit 2 on a bad value, an ``OTEL_*`` one too) -> logging and tracing
(``ling.tracing``; off unless ``OTEL_TRACES_EXPORTER`` says) -> the Zenoh session -> the
metrics (``ling.metrics``: HTTP at LING_METRICS_ADDRESS, and the bus's
``ling/v1/metrics/<service>/<instance>``) -> the service's parts (its ``build``) -> the gRPC
server (mutual TLS and authenticated callers unless LING_INSECURE; health, and reflection when
enabled), for a service whose settings have a gRPC address -> the liveliness token -> the
health checks (``ling.checks``: the bus, the gRPC workers, what the service added with
``Parts.check``; NOT_SERVING and no token while one fails) -> SIGINT or SIGTERM -> ordered
shutdown: NOT_SERVING and the token first, the service's stop hooks, the gRPC server with its
grace, the parts in the reverse order of creation, the metrics, the session, and last the
traces still to export.
A failure to start (an address in use, a store out of reach) is logged on one line and exits 1,
after closing what was opened.

The gRPC server has ``LING_GRPC_WORKERS`` threads for unary calls and ``LING_GRPC_STREAMS``
more for streams, in one pool (``ling.admission``: a stream is refused, not queued, when the
streams' share is taken or its caller holds ``LING_GRPC_STREAMS_PER_CALLER``, so streams never
hold the unary calls' workers; unary calls may run on idle streams' workers, and an admitted
stream may then wait for one like any call), and refuses a call at once when
``LING_GRPC_QUEUE`` calls are waiting for a worker: overload is RESOURCE_EXHAUSTED, never a hang.
"""

from __future__ import annotations

import logging
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from concurrent import futures
from contextlib import ExitStack
from pathlib import Path
from types import FrameType
from typing import Any, Generic, TypeVar

import grpc
import zenoh
from grpc_health.v1 import health, health_pb2, health_pb2_grpc
from grpc_reflection.v1alpha import reflection

from ling import metrics
from ling.admission import Admission
from ling.bus import alive_key, check_session, metrics_key, open_session, reply, serve_channel
from ling.checks import Check, Checks
from ling.logs import setup_logging
from ling.security.pki import Credentials
from ling.security.tokens import TokenVerifier
from ling.security.transport import Authenticator, server_credentials
from ling.settings import (
    GrpcServiceSettings,
    ServiceSettings,
    SettingsError,
    help_text,
    load,
    zenoh_reason,
)
from ling.status import ErrorInterceptor
from ling.tracing import TracingError, setup_tracing, shut_down

log = logging.getLogger(__name__)
S = TypeVar("S", bound=ServiceSettings)
T = TypeVar("T")
GRACE_S = 5.0
#: How often the main thread wakes while the service runs, to run the handler of a signal.
WAKE_S = 0.5


class StartupError(RuntimeError):
    """A service cannot start; the message says why, for the one line ``run`` logs."""


class _Stopped(Exception):
    """SIGINT or SIGTERM before the service was up: unwinds the start."""


class _GrpcServer:
    """A gRPC server with grpc.health.v1 (and reflection, when enabled) for the services added
    to it; mutual TLS and authenticated callers unless the settings say insecure."""

    def __init__(self, settings: GrpcServiceSettings) -> None:
        self.address = settings.grpc_address
        self.reflection = settings.grpc_reflection
        self.credentials = settings.credentials
        authenticate = None
        if self.credentials is not None:
            self.credentials = readable(self.credentials)
            authenticate = Authenticator(TokenVerifier(readable_key(settings.token_key)))
        self.streams = Admission(settings.grpc_streams, settings.grpc_streams_per_caller)
        threads = settings.grpc_workers + settings.grpc_streams
        self.executor = _Workers(threads, thread_name_prefix="grpc")
        # Without SO_REUSEPORT a second process on the same port fails instead of sharing it.
        self.server = grpc.server(
            self.executor,
            interceptors=[ErrorInterceptor(authenticate, self.streams)],
            options=[("grpc.so_reuseport", 0)],
            maximum_concurrent_rpcs=threads + settings.grpc_queue,
        )
        self.health = health.HealthServicer()
        health_pb2_grpc.add_HealthServicer_to_server(self.health, self.server)
        self.names: list[str] = []

    def start(self) -> None:
        """Bind and serve, SERVING for the server and every service; OSError if it cannot bind."""
        if self.reflection:
            names = (*self.names, health.SERVICE_NAME, reflection.SERVICE_NAME)
            reflection.enable_server_reflection(names, self.server)
        try:
            if self.credentials is None:
                bound = self.server.add_insecure_port(self.address)
            else:
                bound = self.server.add_secure_port(
                    self.address, server_credentials(self.credentials)
                )
        except RuntimeError as exc:  # grpc raises on some failures, returns 0 on others
            raise OSError(f"cannot listen on {self.address}: {exc}") from None
        if bound == 0:
            raise OSError(f"cannot listen on {self.address}")
        self.server.start()
        self.serving(True)

    def serving(self, up: bool) -> None:
        """Say SERVING (or NOT_SERVING) for the server and every service."""
        said = health_pb2.HealthCheckResponse
        status = said.SERVING if up else said.NOT_SERVING
        for name in ("", *self.names):
            self.health.set(name, status)

    def stop(self) -> None:
        """Calls in progress get ``GRACE_S`` seconds; new ones are refused."""
        self.server.stop(grace=GRACE_S).wait()


class _Workers(futures.ThreadPoolExecutor):
    """The gRPC server's threads, counting the calls they finished: workers that are all busy
    yet finish calls are working, workers that finish none are stuck."""

    def __init__(self, threads: int, thread_name_prefix: str) -> None:
        super().__init__(threads, thread_name_prefix=thread_name_prefix)
        self.finished = 0
        self._count = threading.Lock()

    def submit(self, fn: Callable[..., T], /, *args: Any, **kwargs: Any) -> futures.Future[T]:
        future = super().submit(fn, *args, **kwargs)
        future.add_done_callback(self._done)
        return future

    def _done(self, future: futures.Future[Any]) -> None:
        with self._count:
            self.finished += 1

    def check(self, wait: float) -> None:
        """Returns when a worker takes a call within ``wait`` s, or the workers finished calls
        meanwhile (busy, but working); raises when none did (a health check)."""
        before = self.finished
        try:
            self.submit(lambda: None).result(timeout=wait)
        except futures.TimeoutError:
            if self.finished == before:
                raise RuntimeError(
                    f"no gRPC worker took a call within {wait:g} s, and none finished one"
                ) from None


def readable(credentials: Credentials) -> Credentials:
    """``credentials`` if every file can be read; else StartupError saying how to get them."""
    for path in (credentials.ca, credentials.cert, credentials.key):
        readable_key(path)
    return credentials


def readable_key(path: Path) -> Path:
    try:
        path.read_bytes()
    except OSError as exc:
        raise StartupError(
            f"cannot read {path} ({exc.strerror}): run `ling certs init` for a development "
            "fleet, or set LING_TLS_CA, LING_TLS_CERT, LING_TLS_KEY and LING_TOKEN_PUBLIC_KEY "
            "(or LING_INSECURE=true, development only)"
        ) from None
    return path


class Parts(Generic[S]):
    """What a service's ``build`` gets: its settings and session, and where to put its parts.

    ``on_close`` registers a part's close (run in the reverse order of registration, after the
    gRPC server stopped); ``on_stop`` a hook run once NOT_SERVING is said, before the server's
    grace (to end long streams); ``serve`` adds a servicer to the gRPC server; ``check`` a
    health check of what the service depends on (``ling.checks``).
    """

    def __init__(
        self,
        settings: S,
        session: zenoh.Session,
        stack: ExitStack,
        server: _GrpcServer | None,
        checks: Checks,
    ) -> None:
        self.settings = settings
        self.session = session
        self._stack = stack
        self._server = server
        self._checks = checks
        self._stop_hooks: list[Callable[[], object]] = []

    def on_close(self, close: Callable[[], object]) -> None:
        self._stack.callback(close)

    def on_stop(self, hook: Callable[[], object]) -> None:
        self._stop_hooks.append(hook)

    def serve(self, name: str, add: Callable[[T, grpc.Server], None], servicer: T) -> None:
        """Serve ``servicer`` as the gRPC service ``name`` (its full name, for health)."""
        if self._server is None:
            raise TypeError(f"{type(self.settings).__name__} has no gRPC address to serve on")
        add(servicer, self._server.server)
        self._server.names.append(name)

    def check(self, name: str, check: Check) -> None:
        """While ``check`` raises or hangs, the service is NOT_SERVING and its token is gone;
        ``name`` says what broke in the log (``store``)."""
        self._checks.add(name, check)


class _Presence:
    """What the fleet sees of a running service: SERVING on grpc.health.v1 and its liveliness
    token; both go while a health check fails, and for good at the shutdown."""

    def __init__(self, session: zenoh.Session, key: str, server: _GrpcServer | None) -> None:
        self._session, self._key, self._server = session, key, server
        self._token: zenoh.LivelinessToken | None = session.liveliness().declare_token(key)

    def say(self, up: bool) -> None:
        if up and self._token is None:  # the token first: declaring it may fail, then again
            self._token = self._session.liveliness().declare_token(self._key)
        if self._server is not None:
            self._server.serving(up)
        if not up:
            self._withdraw_token()

    def withdraw(self) -> None:
        """NOT_SERVING for good (later ``say`` cannot change it) and no token: stopping."""
        if self._server is not None:
            self._server.health.enter_graceful_shutdown()
        self._withdraw_token()

    def _withdraw_token(self) -> None:
        if self._token is not None:
            self._token.undeclare()
            self._token = None


def _expose_metrics(
    service: str, settings: ServiceSettings, session: zenoh.Session, stack: ExitStack
) -> str | None:
    """The process's metrics over HTTP (unless off: None) and on the bus, its name and version
    among them; both stop with the stack. The URL they are served at over HTTP."""
    metrics.SERVICE_INFO.labels(
        service, metrics.version_of(f"ling-{service}"), settings.instance
    ).set(1)
    url = None
    if settings.metrics_address is not None:
        server = metrics.MetricsServer(settings.metrics_address)
        stack.callback(server.close)
        url = server.url
    key = metrics_key(service, settings.instance)
    queryable = session.declare_queryable(key)
    stack.callback(queryable.undeclare)

    def answer(query: zenoh.Query) -> None:
        with query:
            reply(query, key, metrics.exposition(), zenoh.Encoding.TEXT_PLAIN)

    serve_channel(queryable.handler, answer, key, log)
    return url


def run(
    model: type[S],
    build: Callable[[Parts[S]], None],
    doc: str,
    *,
    argv: Sequence[str] | None = None,
) -> int:
    """Run the service of settings ``model`` until a signal; the process's exit status.

    ``doc`` (the ``__main__`` docstring) heads ``--help``.
    """
    args = sys.argv[1:] if argv is None else argv
    if list(args) in (["-h"], ["--help"]):
        print(help_text(model, doc))
        return 0
    if args:  # settings come from the environment only: a stray word is a mistake, say so
        print(
            f"{model.SERVICE}: takes no arguments, only -h/--help (settings are LING_* variables),"
            f" not {' '.join(args)!r}",
            file=sys.stderr,
        )
        return 2
    try:
        settings = load(model)
    except SettingsError as exc:
        print(f"{model.SERVICE}: bad configuration: {exc}", file=sys.stderr)
        return 2
    setup_logging(model.SERVICE, settings.log_level, settings.log_format, settings.log_fields)
    try:
        tracer = setup_tracing(model.SERVICE)
    except TracingError as exc:
        print(f"{model.SERVICE}: bad configuration: {exc}", file=sys.stderr)
        return 2
    if settings.insecure:
        log.warning(
            "INSECURE (LING_INSECURE): plaintext gRPC and Zenoh, and no caller is authenticated;"
            " for a development machine only"
        )
    up = threading.Event()
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()
        if not up.is_set():
            raise _Stopped

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        return _serve(model, settings, build, up, stop)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if tracer is not None:
            shut_down(tracer)  # exports the spans still waiting


def _serve(
    model: type[S],
    settings: S,
    build: Callable[[Parts[S]], None],
    up: threading.Event,
    stop: threading.Event,
) -> int:
    """From the session to the shutdown: 0, or 1 when the service cannot start."""
    with ExitStack() as stack:
        try:
            credentials = settings.credentials
            secured = None if credentials is None else readable(credentials)
            session = stack.enter_context(open_session(settings.zenoh, secured))
            metrics_url = _expose_metrics(model.SERVICE, settings, session, stack)
            server = None
            if isinstance(settings, GrpcServiceSettings):
                server = _GrpcServer(settings)
            checks = Checks(settings.health_interval, settings.health_timeout)
            checks.add("bus", lambda: check_session(session, settings.zenoh))
            if server is not None:
                wait = settings.health_timeout / 2  # within the check's own timeout
                checks.add("grpc workers", lambda: server.executor.check(wait))
            parts = Parts(settings, session, stack, server, checks)
            build(parts)
            if server is not None:
                server.start()
                stack.callback(server.stop)  # before the parts: they were made before it
                log.info(
                    "serving gRPC on %s (%s)",
                    server.address,
                    "plaintext" if server.credentials is None else "mutual TLS",
                )
            if metrics_url is not None:
                log.info("serving metrics on %s", metrics_url)
            presence = _Presence(session, alive_key(model.SERVICE, settings.instance), server)
            up.set()
            checks.start(presence.say)
        except _Stopped:
            log.info("stopped while starting")
            return 0
        except Exception as exc:  # one line for the operator; the traceback in DEBUG
            reason = zenoh_reason(exc) if isinstance(exc, zenoh.ZError) else str(exc)
            log.error("cannot start: %s", " ".join(reason.split()) or type(exc).__name__)
            log.debug("the failure to start", exc_info=True)
            return 1
        # Python runs a signal's handler on this thread, and only once it wakes: a signal the
        # kernel gave another thread would wait for good behind an untimed wait.
        while not stop.wait(WAKE_S):
            pass
        log.info("stopping")
        checks.stop()
        presence.withdraw()
        for hook in parts._stop_hooks:
            hook()
    return 0
