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

from ling.errors import PermissionDenied, quote


class Kind(Enum):
    SERVICE = "service"  # a fleet service, by its certificate
    TRAINER = "trainer"  # a person, by a token of the fleet's key
    MACHINE = "machine"  # any other fleet certificate, without a token: health checks only


#: The common names of the services' certificates: a call without a token is theirs.
SERVICES = frozenset({"translator", "learner", "knowledge"})
#: The services that act for trainers (the learner puts and looks up knowledge for a session's
#: trainer); every other service acts only as itself.
DELEGATES = frozenset({"learner"})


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
        if self.kind is not Kind.TRAINER:
            return f"{self.kind.value} {self.name}"
        role = "admin" if self.admin else "trainer"
        return f"{role} {self.name} of fleet {self.fleet}"

    def may_act_for(self, trainer: str, fleet: str) -> bool:
        """Whether this principal may act as ``trainer`` of ``fleet``: the trainer, an admin of
        that fleet, or a service that acts for trainers (``DELEGATES``)."""
        if self.is_service:
            return self.name in DELEGATES
        if self.kind is Kind.MACHINE or self.fleet != fleet:
            return False
        return self.admin or self.name == trainer

    def check_acts_for(self, trainer: str, fleet: str, what: str) -> None:
        """PermissionDenied unless ``may_act_for``; ``what`` says what was asked."""
        if not self.may_act_for(trainer, fleet):
            raise PermissionDenied(
                f"{self} may not {what} for trainer {quote(trainer)} of fleet {quote(fleet)}"
            )


_current: contextvars.ContextVar[Principal | None] = contextvars.ContextVar(
    "principal", default=None
)


def current() -> Principal | None:
    """The caller of the call being handled; None on a fleet that runs insecure."""
    return _current.get()


def bind(principal: Principal | None) -> None:
    """Make ``principal`` the caller of what this thread handles now."""
    _current.set(principal)


def on_behalf(trainer: str, fleet: str, what: str) -> tuple[str, str]:
    """The trainer and fleet a call acts for, with the request's ``trainer`` and ``fleet``.

    A trainer acts as themself in their own fleet (an empty field is theirs; another name is
    PermissionDenied unless they are that fleet's admin); a service that acts for trainers, and
    any caller of a fleet that runs insecure, for whoever the request names; another service
    for nobody.
    """
    caller = current()
    if caller is None:
        return trainer, fleet
    if caller.is_service:
        caller.check_acts_for(trainer, fleet, what)
        return trainer, fleet
    trainer, fleet = trainer or caller.name, fleet or caller.fleet
    caller.check_acts_for(trainer, fleet, what)
    return trainer, fleet


def in_person(trainer: str, fleet: str, what: str) -> tuple[str, str]:
    """The trainer and fleet of a call that a trainer makes only as themself, such as vouching
    for another's entry: neither an admin nor a service may do it for them (one person, one
    confirmation); on an insecure fleet, whoever the request names."""
    caller = current()
    if caller is None:
        return trainer, fleet
    if caller.is_service or trainer not in ("", caller.name) or fleet not in ("", caller.fleet):
        raise PermissionDenied(f"{caller} may not {what} for anyone but themself")
    return caller.name, caller.fleet


def authorize(trainer: str, fleet: str, what: str) -> None:
    """PermissionDenied unless the caller may act as ``trainer`` of ``fleet`` (a thing of
    theirs: an entry, a session); anyone may on a fleet that runs insecure."""
    caller = current()
    if caller is not None:
        caller.check_acts_for(trainer, fleet, what)


def sees(caller: Principal | None, trainer: str, fleet: str, shared: bool) -> bool:
    """Whether ``caller`` may see a thing of ``trainer`` of ``fleet`` (a knowledge entry):
    their own, or one shared in their fleet; an admin sees the whole fleet; a service, and
    anyone on an insecure fleet, sees everything."""
    if caller is None or caller.is_service:
        return True
    if caller.kind is Kind.MACHINE or caller.fleet != fleet:
        return False
    return shared or caller.admin or caller.name == trainer


def authorize_delegate(what: str) -> None:
    """PermissionDenied unless the caller is a service that acts for trainers (the learner),
    for what changes every fleet's behaviour at once (teaching the translator directly); anyone
    may on a fleet that runs insecure."""
    caller = current()
    if caller is not None and not (caller.is_service and caller.name in DELEGATES):
        raise PermissionDenied(f"{caller} may not {what}: only {', '.join(sorted(DELEGATES))} may")


def authorize_service(what: str) -> None:
    """PermissionDenied unless the caller is a fleet service, for what spans every fleet (the
    translator reading what all fleets vouch for); anyone may on a fleet that runs insecure."""
    caller = current()
    if caller is not None and not caller.is_service:
        raise PermissionDenied(f"{caller} may not {what}: only the fleet's services may")
