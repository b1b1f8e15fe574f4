"""What every service's ``__main__`` does the same way: --help, configuration, logging, stop,
and a gRPC server with health and reflection.

The log line format names the service, so that interleaved logs of a fleet stay readable.
"""

from __future__ import annotations

import logging
import signal
import sys
import threading
from collections.abc import Callable
from concurrent import futures
from typing import TypeVar

import grpc
from grpc_health.v1 import health, health_pb2, health_pb2_grpc
from grpc_reflection.v1alpha import reflection

from ling.status import ErrorInterceptor

C = TypeVar("C")


def configure(
    name: str, doc: str, config_doc: str, load: Callable[[], C], level: Callable[[C], str]
) -> C | int:
    """The service's configuration, or the exit code: 0 after --help, 2 on bad settings."""
    if len(sys.argv) > 1 and sys.argv[1] in ("-h", "--help"):
        print(doc, "\n", config_doc, sep="")
        return 0
    try:
        config = load()
    except (ValueError, OSError) as exc:
        print(f"{name}: bad configuration: {exc}", file=sys.stderr)
        return 2
    logging.basicConfig(level=level(config), format=f"%(asctime)s %(levelname)s {name} %(message)s")
    return config


def stop_signal() -> threading.Event:
    """An event set by SIGINT or SIGTERM."""
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    return stop


class GrpcServer:
    """A service's gRPC server with grpc.health.v1 and reflection, the same in every service.

    ``add`` registers the servicer(s), ``start`` binds and says SERVING (for the server and the
    named service), ``stop`` says NOT_SERVING first, then gives calls ``grace`` seconds.
    """

    def __init__(self, service: str, address: str, workers: int = 8) -> None:
        self.service, self.address = service, address
        self.server = grpc.server(
            futures.ThreadPoolExecutor(max_workers=workers), interceptors=[ErrorInterceptor()]
        )
        self.health = health.HealthServicer()
        health_pb2_grpc.add_HealthServicer_to_server(self.health, self.server)
        names = (service, health.SERVICE_NAME, reflection.SERVICE_NAME)
        reflection.enable_server_reflection(names, self.server)

    def start(self) -> None:
        """Bind and serve; OSError when the address cannot be bound."""
        try:
            bound = self.server.add_insecure_port(self.address)
        except RuntimeError as exc:  # grpc raises on some failures, returns 0 on others
            raise OSError(f"cannot listen on {self.address}: {exc}") from None
        if bound == 0:
            raise OSError(f"cannot listen on {self.address}")
        self.server.start()
        for name in ("", self.service):
            self.health.set(name, health_pb2.HealthCheckResponse.SERVING)

    def stop(self, grace: float = 5.0) -> None:
        self.health.enter_graceful_shutdown()
        self.server.stop(grace=grace).wait()
