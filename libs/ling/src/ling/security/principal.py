"""Who is calling: the principal a verified credential names, for the call being handled.

A call reaches a service over mutual TLS, so its peer always shows a certificate of the fleet's
CA. A service's certificate (``learner``, ``translator``, ...) makes the call the service's own;
any other certificate (an operator's machine, the console) must carry a trainer's bearer token
too, and the call is the trainer's. ``ling.status.ErrorInterceptor`` sets the principal before a
handler runs; handlers read it with ``current``.
"""

from __future__ import annotations

import contextvars
from dataclasses import dataclass
from enum import Enum

from ling.errors import PermissionDenied


class Kind(Enum):
    SERVICE = "service"  # a fleet service, by its certificate
    TRAINER = "trainer"  # a person, by a token of the fleet's key


#: The common names of the services' certificates: the callers trusted to act for trainers.
SERVICES = frozenset({"translator", "learner", "knowledge", "console"})


@dataclass(frozen=True)
class Principal:
    kind: Kind
    name: str  # the service, or the trainer
    fleet: str = ""  # a trainer's fleet; empty for a service
    admin: bool = False  # a trainer who may act for the fleet's other trainers

    @property
    def is_service(self) -> bool:
        return self.kind is Kind.SERVICE

    def __str__(self) -> str:
        if self.is_service:
            return f"service {self.name}"
        role = "admin" if self.admin else "trainer"
        return f"{role} {self.name} of fleet {self.fleet}"

    def may_act_for(self, trainer: str, fleet: str) -> bool:
        """Whether this principal may act as ``trainer`` of ``fleet``: the trainer, an admin of
        that fleet, or a service."""
        if self.is_service:
            return True
        if self.fleet != fleet:
            return False
        return self.admin or self.name == trainer

    def check_acts_for(self, trainer: str, fleet: str, what: str) -> None:
        """PermissionDenied unless ``may_act_for``; ``what`` says what was asked."""
        if not self.may_act_for(trainer, fleet):
            raise PermissionDenied(f"{self} may not {what} of trainer {trainer} of fleet {fleet}")


_current: contextvars.ContextVar[Principal | None] = contextvars.ContextVar(
    "principal", default=None
)


def current() -> Principal | None:
    """The caller of the call being handled; None on a fleet that runs insecure."""
    return _current.get()


def bind(principal: Principal | None) -> contextvars.Token[Principal | None]:
    """Make ``principal`` the current caller; ``unbind`` with the token when the call ends."""
    return _current.set(principal)


def unbind(token: contextvars.Token[Principal | None]) -> None:
    _current.reset(token)
