"""Domain errors: what a service refuses and why, in words its client may read.

Servicers and the domain modules under them (stores, session manager, engine) raise these;
``ling.status`` maps each class to one gRPC status code at the server's edge, so that no
handler picks a code and no domain module imports grpc. A message quotes client input only
through ``quote``, so a long input never comes back in full.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

#: Characters of a client's input that an error message quotes.
QUOTE_LENGTH = 80


def quote(value: str) -> str:
    """``repr(value)``, cut to QUOTE_LENGTH characters of the value and saying how long it was."""
    if len(value) <= QUOTE_LENGTH:
        return repr(value)
    return f"{value[:QUOTE_LENGTH]!r}... ({len(value):,} characters)"


class DomainError(Exception):
    """A request the domain refuses; the message says why."""


class InvalidArgument(DomainError, ValueError):
    """A request field that is wrong whatever the state: which field, and what it may be.

    ``field`` is its path in the request message, as google.rpc.BadRequest writes it:
    ``entry.command``, ``pairs[2].formula``.
    """

    def __init__(self, field: str, description: str) -> None:
        super().__init__(f"{field}: {description}")
        self.field, self.description = field, description


@contextmanager
def within(path: str) -> Iterator[None]:
    """Checks inside report their fields as parts of ``path``: ``within("entry")`` turns a
    violation of ``command`` into one of ``entry.command``."""
    try:
        yield
    except InvalidArgument as exc:
        raise InvalidArgument(f"{path}.{exc.field}", exc.description) from None


class NotFound(DomainError):
    """What the request names does not exist (a session, an entry, a robot)."""


class Unauthenticated(DomainError):
    """The call carries no credential the service accepts (no token, an expired one)."""


class PermissionDenied(DomainError):
    """The caller may not do this to what it names (another trainer's entry)."""


class FailedPrecondition(DomainError):
    """The request is valid but the state does not allow it now (a busy robot, a finished
    session); the client must change the state first, not retry."""


class Aborted(DomainError):
    """A concurrent change won (optimistic retries ran out); retrying the request may pass."""


class ResourceExhausted(DomainError):
    """A bounded resource ran out for this caller (a watcher that fell too far behind)."""


class Unavailable(DomainError):
    """Something the service depends on (a robot, a peer service) cannot be reached now;
    retrying later may pass."""


class DeadlineExceeded(DomainError):
    """The work did not finish in the time the service gives it."""
