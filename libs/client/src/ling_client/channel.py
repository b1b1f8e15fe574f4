"""The one place where a gRPC channel to a LING service is made.

Every client of the SDK dials through ``open_channel``, so that deadlines, retries, keepalive
and credentials are decided once for the fleet:

- retries: a call of a method that is safe to repeat (each client names its own: reads, and
  writes whose second try changes nothing) that ends UNAVAILABLE (the service is starting,
  restarting or its connection broke) is tried again with exponential backoff, by gRPC itself,
  from the retry policy in the channel's service config. Calls that must not run twice
  (StartTask, Feedback, Put, Learn, ...) and other codes reach the caller at once, as
  ``grpc.RpcError``;
- keepalive: a long stream (WatchSession, Watch) pings its connection so that a peer that
  vanished is noticed, no more often than a gRPC server accepts by default (every 5 minutes),
  or the server would answer with GOAWAY ``too_many_pings``;
- traces: every call carries the caller's trace context in its metadata and is a CLIENT span
  (``ling.tracing.ClientTracing``), so that a service's calls to others are one trace;
- credentials: the fleet's services accept only mutual TLS (``ChannelSettings.secured``: a
  process's certificate, and a trainer's token for a trainer's calls); None dials in plaintext,
  which only a fleet that runs with LING_INSECURE accepts.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import grpc

from ling.security import pki
from ling.security.pki import Credentials
from ling.security.transport import channel_credentials
from ling.tracing import ClientTracing
from ling_client.closing import Closing

DEFAULT_TIMEOUT = 10.0


@dataclass(frozen=True)
class Retry:
    """gRPC's retry policy for UNAVAILABLE (gRFC A6); ``attempts`` includes the first call and
    gRPC caps it at 5. The n-th retry waits a random time up to
    ``min(initial * multiplier ** (n - 1), maximum)`` seconds."""

    attempts: int = 5
    initial_backoff: float = 0.2
    max_backoff: float = 5.0
    multiplier: float = 2.0

    def __post_init__(self) -> None:
        if not 2 <= self.attempts <= 5:
            raise ValueError(f"retry attempts must lie in [2, 5], not {self.attempts}")
        if self.initial_backoff <= 0 or self.max_backoff < self.initial_backoff:
            raise ValueError("retry backoffs must be positive, the maximum not below the initial")
        if self.multiplier < 1:
            raise ValueError(f"the backoff multiplier must be at least 1, not {self.multiplier}")


@dataclass(frozen=True)
class Keepalive:
    """HTTP/2 pings while calls are open: every ``interval`` s, the connection given up after
    ``timeout`` s without an answer."""

    interval: float = 300.0
    timeout: float = 20.0


@dataclass(frozen=True)
class ChannelSettings:
    """How a client reaches a service; the defaults suit a fleet on one network."""

    timeout: float = DEFAULT_TIMEOUT  # default deadline of a unary call, seconds
    retry: Retry | None = field(default_factory=Retry)  # None: no retries
    keepalive: Keepalive = field(default_factory=Keepalive)
    credentials: grpc.ChannelCredentials | None = None  # None: plaintext (insecure)
    # The name the server's certificate must hold, when it is not the address's host: one
    # replica calling another at its pod's IP, which no certificate names.
    server_name: str | None = None

    @classmethod
    def secured(
        cls, credentials: Credentials | None, token: str | None = None, **given: Any
    ) -> ChannelSettings:
        """Mutual TLS with a process's ``credentials`` (a service's: calls as the service), and
        calls as the trainer of ``token`` when given; None: plaintext, for an insecure fleet."""
        if credentials is None:
            return cls(**given)
        return cls(credentials=channel_credentials(credentials, token), **given)


def trainer_channel(
    token: str | None = None, pki_dir: Path | None = None, **given: Any
) -> ChannelSettings:
    """How a trainer's own script calls the fleet: mutual TLS with this machine's certificate
    (``operator`` in ``pki_dir``, by default LING_PKI_DIR, else var/pki), every call as the
    trainer of ``token`` (by default LING_TOKEN; ``ling token issue NAME`` makes one)."""
    token = token or os.environ.get("LING_TOKEN")
    if not token:
        raise ValueError("no token: set LING_TOKEN (`ling token issue NAME` makes one)")
    directory = pki_dir or Path(os.environ.get("LING_PKI_DIR") or pki.DEFAULT_DIR)
    return ChannelSettings.secured(pki.credentials(directory, pki.OPERATOR), token, **given)


def service_config(retry: Retry, methods: Sequence[tuple[str, str]]) -> str:
    """The channel's service config (JSON): the retry policy for ``methods``, each a full
    service name and a method name."""
    policy = {
        "maxAttempts": retry.attempts,
        "initialBackoff": f"{retry.initial_backoff}s",
        "maxBackoff": f"{retry.max_backoff}s",
        "backoffMultiplier": retry.multiplier,
        "retryableStatusCodes": ["UNAVAILABLE"],
    }
    names = [{"service": service, "method": method} for service, method in methods]
    return json.dumps({"methodConfig": [{"name": names, "retryPolicy": policy}]})


def open_channel(
    address: str,
    settings: ChannelSettings | None = None,
    retryable: Sequence[tuple[str, str]] = (),
) -> grpc.Channel:
    """A channel to ``address`` (host:port) with the fleet's keepalive and credentials, and
    retries for the ``retryable`` (service, method) pairs."""
    settings = settings or ChannelSettings()
    options: list[tuple[str, int | str]] = [
        ("grpc.keepalive_time_ms", int(settings.keepalive.interval * 1000)),
        ("grpc.keepalive_timeout_ms", int(settings.keepalive.timeout * 1000)),
    ]
    if settings.retry is None or not retryable:
        options.append(("grpc.enable_retries", 0))
    else:
        options.append(("grpc.service_config", service_config(settings.retry, retryable)))
    if settings.server_name is not None:
        options.append(("grpc.ssl_target_name_override", settings.server_name))
    if settings.credentials is None:
        channel = grpc.insecure_channel(address, options=options)
    else:
        channel = grpc.secure_channel(address, settings.credentials, options=options)
    return grpc.intercept_channel(channel, ClientTracing())


class Client(Closing):
    """A channel to one service and the default deadline of its calls; a context manager.

    ``channel`` is public so that a caller can reach services the SDK does not wrap on the
    same connection (grpc.health.v1, reflection).
    """

    #: The service's full name, and the methods that may run twice with the effect of once.
    SERVICE: ClassVar[str]
    RETRYABLE: ClassVar[tuple[str, ...]]

    def __init__(self, address: str, settings: ChannelSettings | None = None) -> None:
        self.address = address
        self.settings = settings or ChannelSettings()
        retryable = [(self.SERVICE, method) for method in self.RETRYABLE]
        self.channel = open_channel(address, self.settings, retryable)

    def deadline(self, timeout: float | None) -> float:
        """The deadline of one call: the caller's, else the client's default."""
        return self.settings.timeout if timeout is None else timeout

    def close(self) -> None:
        self.channel.close()
