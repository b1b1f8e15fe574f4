"""Prometheus metrics: what every service counts, and where the fleet reads them.

Every service process registers its figures in prometheus-client's default registry: the ones
here, which the library itself keeps (the gRPC server's calls by method and code, the Zenoh
messages in and out by kind of key, the service's name and version), and the service's own, in
its ``metrics`` module, named after the service (``learner_steps_total``). ``ling.service.run``
serves them two ways: over HTTP at ``LING_METRICS_ADDRESS`` (``MetricsServer``, for Prometheus)
and as the answer to a query on the bus at ``ling/v1/metrics/<service>/<instance>`` (for
``ling status``, which reaches every instance through the router, wherever it runs). Labels
are bounded sets (methods, codes, kinds, results): never a session's or a robot's id.
"""

from __future__ import annotations

from importlib import metadata

from prometheus_client import REGISTRY, Counter, Gauge, Histogram, generate_latest
from prometheus_client.exposition import start_http_server

#: Latency buckets (seconds) from a fast in-memory call to a slow robot: one set for the fleet,
#: so that latency panels compare like with like.
LATENCY_BUCKETS = (0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30)

SERVICE_INFO = Gauge(
    "ling_service_info",
    "The service this process runs, its version and its instance on the bus (always 1).",
    ["service", "version", "ling_instance"],  # not "instance": Prometheus's target label
)
GRPC_HANDLED = Counter(
    "grpc_server_handled_total",
    "gRPC calls answered, by service, method and status code.",
    ["grpc_service", "grpc_method", "grpc_code"],
)
GRPC_SECONDS = Histogram(
    "grpc_server_handling_seconds",
    "Time from a gRPC call's arrival to its answer (a stream: to its end).",
    ["grpc_service", "grpc_method"],
    buckets=LATENCY_BUCKETS,
)
ZENOH_MESSAGES = Counter(
    "ling_zenoh_messages_total",
    "Zenoh messages: puts, queries and replies, sent (out) and handled (in), by kind of key.",
    ["direction", "kind"],
)


def version_of(distribution: str) -> str:
    """The installed version of a service's distribution; ``unknown`` when not installed."""
    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return "unknown"


class MetricsServer:
    """The process's metrics over HTTP at ``address`` (host:port; port 0: any free one),
    ``/metrics`` in Prometheus's text format; ``close`` stops it."""

    def __init__(self, address: str) -> None:
        host, _, port = address.rpartition(":")
        try:
            self._server, self._thread = start_http_server(int(port), addr=host.strip("[]"))
        except OSError as exc:
            raise OSError(f"cannot serve metrics on {address}: {exc.strerror}") from None
        self.url = f"http://{host}:{self._server.server_port}/metrics"

    def close(self) -> None:
        self._server.shutdown()
        self._server.server_close()
        self._thread.join()


def exposition() -> bytes:
    """Every metric of the process, in Prometheus's text format (what ``/metrics`` serves)."""
    return generate_latest(REGISTRY)
