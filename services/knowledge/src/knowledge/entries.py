"""The entry model: what a trainer taught, its id, how commands are normalized, what is valid.

An entry's id is derived from (normalized command, canonical formula, environment, trainer), so
teaching the same pair again finds the same entry and only counts. Every request is validated
here, before any store sees it; the errors below are the domain's, mapped to gRPC status codes
by the servicer alone.
"""

from __future__ import annotations

import enum
import hashlib
import re
import unicodedata
from collections.abc import Mapping
from dataclasses import dataclass

from ling.gltl.formula import FormulaError
from ling.gltl.parser import parse

MAX_COMMAND = 1_000
#: Longest trainer, robot, fleet, environment name or id.
MAX_NAME = 200
MAX_K = 50
#: Words, keeping inner apostrophes ("don't"); punctuation and case do not change a command.
_WORD = re.compile(r"[^\W_]+(?:'[^\W_]+)*")


class KnowledgeError(Exception):
    """A request the domain refuses; the message says why."""


class InvalidRequest(KnowledgeError):
    pass


class NotFound(KnowledgeError):
    pass


class PermissionDenied(KnowledgeError):
    pass


class FailedPrecondition(KnowledgeError):
    pass


class Lagged(KnowledgeError):
    """A watcher that fell too far behind the change feed and was dropped."""


class Scope(enum.Enum):
    PRIVATE = "private"
    FLEET = "fleet"


class ChangeKind(enum.Enum):
    PUT = "put"
    SCOPE = "scope"
    DELETE = "delete"


@dataclass(frozen=True)
class Draft:
    """A validated teaching: what a put carries before the store counts it."""

    command: str
    formula: str
    environment: str
    trainer: str
    robot: str
    fleet: str
    scope: Scope

    @property
    def id(self) -> str:
        return entry_id(self.command, self.formula, self.environment, self.trainer)


@dataclass(frozen=True)
class Entry:
    """A stored entry; timestamps are microseconds since the Unix epoch."""

    id: str
    command: str
    formula: str
    environment: str
    trainer: str
    robot: str
    fleet: str
    scope: Scope
    taught_count: int
    used_count: int
    created: int
    updated: int

    def fields(self) -> dict[str, str | int]:
        """Flat fields, as a Redis hash, a SQLite row or a JSON object holds them."""
        return {
            "id": self.id,
            "command": self.command,
            "formula": self.formula,
            "environment": self.environment,
            "trainer": self.trainer,
            "robot": self.robot,
            "fleet": self.fleet,
            "scope": self.scope.value,
            "taught_count": self.taught_count,
            "used_count": self.used_count,
            "created": self.created,
            "updated": self.updated,
        }

    @classmethod
    def from_fields(cls, fields: Mapping[str, str | int]) -> Entry:
        """The inverse of ``fields``; numbers may come back as strings (Redis)."""
        return cls(
            id=str(fields["id"]),
            command=str(fields["command"]),
            formula=str(fields["formula"]),
            environment=str(fields["environment"]),
            trainer=str(fields["trainer"]),
            robot=str(fields["robot"]),
            fleet=str(fields["fleet"]),
            scope=Scope(fields["scope"]),
            taught_count=int(fields["taught_count"]),
            used_count=int(fields["used_count"]),
            created=int(fields["created"]),
            updated=int(fields["updated"]),
        )


@dataclass(frozen=True)
class Change:
    """One step of the change feed: the entry after it (before it, for a delete)."""

    kind: ChangeKind
    entry: Entry
    revision: str


@dataclass(frozen=True)
class Query:
    """A validated lookup."""

    command: str
    trainer: str
    fleet: str
    environment: str
    k: int


def normalize(command: str) -> str:
    """Lowercase words separated by single spaces: "Go to the Kitchen!" is "go to the kitchen"."""
    text = unicodedata.normalize("NFKC", command).replace("\u2019", "'").casefold()
    return " ".join(_WORD.findall(text))


def entry_id(command: str, formula: str, environment: str, trainer: str) -> str:
    """128 bits of SHA-256 in hex: never a '/', the same for the same teaching."""
    key = "\x1f".join((normalize(command), formula, environment, trainer))
    return hashlib.sha256(key.encode()).hexdigest()[:32]


def revision_order(revision: str) -> tuple[int, ...]:
    """Revisions compare as numbers: "12" (SQLite rowid) or "1734-3" (Redis stream id)."""
    return tuple(int(part) for part in revision.split("-"))


def canonical_formula(text: str) -> str:
    try:
        return str(parse(text))
    except FormulaError as exc:
        raise InvalidRequest(f"formula {text!r} does not parse: {exc}") from None


def check_command(command: str) -> str:
    if not command.strip() or len(command) > MAX_COMMAND:
        raise InvalidRequest(f"command must be 1 to {MAX_COMMAND:,} characters")
    if not normalize(command):
        raise InvalidRequest(f"command {command!r} has no words")
    return command.strip()


def check_name(what: str, value: str, *, required: bool) -> str:
    if required and not value.strip():
        raise InvalidRequest(f"{what} must not be empty")
    if len(value) > MAX_NAME:
        raise InvalidRequest(f"{what} must be at most {MAX_NAME} characters")
    return value


def check_id(value: str, what: str = "id") -> str:
    check_name(what, value, required=True)
    if "/" in value:
        raise InvalidRequest(f"{what} must not contain '/': {value!r}")
    return value


def draft(
    command: str,
    formula: str,
    environment: str,
    trainer: str,
    robot: str,
    fleet: str,
    scope: Scope,
) -> Draft:
    """A put's entry, validated, with the formula in its canonical printing."""
    if scope is Scope.FLEET and not fleet:
        raise InvalidRequest("an entry shared with the fleet needs a fleet")
    return Draft(
        command=check_command(command),
        formula=canonical_formula(formula),
        environment=check_name("environment", environment, required=False),
        trainer=check_name("trainer", trainer, required=True),
        robot=check_name("robot", robot, required=False),
        fleet=check_name("fleet", fleet, required=False),
        scope=scope,
    )


def query(command: str, trainer: str, fleet: str, environment: str, k: int) -> Query:
    if not 1 <= k <= MAX_K:
        raise InvalidRequest(f"k must be 1 to {MAX_K}, not {k}")
    return Query(
        command=check_command(command),
        trainer=check_name("trainer", trainer, required=True),
        fleet=check_name("fleet", fleet, required=False),
        environment=check_name("environment", environment, required=False),
        k=k,
    )
