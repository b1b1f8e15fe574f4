"""gRPC with mutual TLS, and the caller each call is authenticated as.

A server asks every client for a certificate of the fleet's CA and refuses the handshake
without one, so plaintext and unknown machines never reach a handler. ``Authenticator`` then
names the caller: a trainer when the call carries a bearer token (``authorization: Bearer
<jwt>``), else the service its certificate names; any other certificate without a token is
UNAUTHENTICATED.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import grpc

from ling.errors import Unauthenticated
from ling.security.pki import Credentials
from ling.security.principal import SERVICES, Kind, Principal
from ling.security.tokens import TokenVerifier

#: Methods any holder of a fleet certificate may call without a token: probes and discovery.
OPEN_PREFIXES = ("/grpc.health.v1.Health/", "/grpc.reflection.")


def server_credentials(credentials: Credentials) -> grpc.ServerCredentials:
    """TLS with this service's certificate; clients must show one of the same CA."""
    ca, cert, key = credentials.read()
    return grpc.ssl_server_credentials(
        [(key, cert)], root_certificates=ca, require_client_auth=True
    )


def channel_credentials(
    credentials: Credentials, token: str | None = None
) -> grpc.ChannelCredentials:
    """Mutual TLS with ``credentials``; with ``token``, every call carries it as the trainer's."""
    ca, cert, key = credentials.read()
    transport = grpc.ssl_channel_credentials(ca, private_key=key, certificate_chain=cert)
    if token is None:
        return transport
    return grpc.composite_channel_credentials(transport, grpc.access_token_call_credentials(token))


def bearer(metadata: Sequence[Any] | None) -> str | None:
    """The bearer token of a call's metadata ((key, value) pairs), if it carries one."""
    for key, value in metadata or ():
        if key == "authorization":
            text = value.decode() if isinstance(value, bytes) else value
            scheme, _, token = text.partition(" ")
            if scheme.lower() == "bearer" and token.strip():
                return token.strip()
            raise Unauthenticated("the authorization metadata must be 'Bearer <token>'")
    return None


class Authenticator:
    """The principal of a call, from its peer's certificate and its token."""

    def __init__(self, verifier: TokenVerifier) -> None:
        self.verifier = verifier

    def __call__(self, method: str, context: grpc.ServicerContext) -> Principal:
        found: bytes | list[bytes] = context.auth_context().get("x509_common_name") or []
        names = [found] if isinstance(found, bytes) else list(found)
        if not names:
            raise Unauthenticated("the connection shows no client certificate")
        machine = names[0].decode(errors="replace")
        token = bearer(context.invocation_metadata())
        if token is not None:
            return self.verifier.verify(token)
        if machine in SERVICES:
            return Principal(Kind.SERVICE, machine)
        if method.startswith(OPEN_PREFIXES):
            return Principal(Kind.MACHINE, machine)  # may ask, and may act for nobody
        raise Unauthenticated(
            f"{machine!r} is not a service: a trainer's call needs a token "
            "(ling token issue TRAINER --fleet FLEET)"
        )
