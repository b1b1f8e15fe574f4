"""The entry model: what a trainer taught, its id, how commands are normalized, what is valid.

An entry belongs to a trainer of a fleet: two trainers called "alice" in two fleets are two
people. Its id is derived from (normalized command, canonical formula, environment, trainer,
fleet), so the same trainer teaching the same pair again finds the same entry and only counts
(an entry put before the fleet was part of the id keeps its ``legacy_id``). Another trainer's
shared entry is trusted (a robot may carry it out without feedback) only once enough other
trainers of the fleet confirmed it (``trusted``): one trainer alone cannot make every robot of
the fleet do what they like. Every request is validated here, before any store sees it, against
``ling.limits``; what is refused raises a ``ling.errors`` class, which the server's interceptor
maps to a status code.
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import json
import re
import unicodedata
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ling.errors import InvalidArgument, ResourceExhausted, quote
from ling.gltl.formula import normal_form
from ling.gltl.parser import parse_field
from ling.limits import MAX_MATCHES, check_id, check_name, check_range, check_text

#: Hex digits of an id: 128 bits.
ID_LENGTH = 32
#: Words, keeping inner apostrophes ("don't"); punctuation and case do not change a command.
_WORD = re.compile(r"[^\W_]+(?:'[^\W_]+)*")


class Lagged(ResourceExhausted):
    """A watcher that fell too far behind the change feed and was dropped."""


class Scope(enum.Enum):
    PRIVATE = "private"
    FLEET = "fleet"


class ChangeKind(enum.Enum):
    PUT = "put"
    SCOPE = "scope"
    DELETE = "delete"
    CONFIRM = "confirm"


@dataclass(frozen=True)
class Confirmation:
    """Another trainer vouched for a shared entry, at ``time`` (microseconds since the epoch)."""

    trainer: str
    time: int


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


@dataclass(frozen=True)
class Entry(Draft):
    """A stored teaching: its id (``entry_id``), counts, times in microseconds since the Unix
    epoch, and who confirmed it, first first."""

    id: str
    taught_count: int
    used_count: int
    created: int
    updated: int
    confirmations: tuple[Confirmation, ...] = ()

    def fields(self) -> dict[str, str | int]:
        """Flat fields, as a Redis hash, a SQLite row or a JSON object holds them (the
        confirmations as a JSON list of [trainer, time])."""
        confirmations = [[c.trainer, c.time] for c in self.confirmations]
        return {
            **vars(self),
            "scope": self.scope.value,
            "confirmations": json.dumps(confirmations, separators=(",", ":")),
        }

    @classmethod
    def from_fields(cls, fields: Mapping[str, str | int]) -> Entry:
        """The inverse of ``fields``; numbers may come back as strings (Redis); an entry
        stored before confirmations existed has none."""
        values: dict[str, Any] = {
            name: int(fields[name]) if name in _NUMBERS else str(fields[name]) for name in _NAMES
        }
        confirmations = json.loads(str(fields.get("confirmations", "[]")))
        return cls(
            **values,
            scope=Scope(fields["scope"]),
            confirmations=tuple(Confirmation(str(t), int(at)) for t, at in confirmations),
        )

    def confirmed_by(self, trainer: str) -> bool:
        return any(c.trainer == trainer for c in self.confirmations)


_NUMBERS = {"taught_count", "used_count", "created", "updated"}
_NAMES = [f.name for f in dataclasses.fields(Entry) if f.name not in ("scope", "confirmations")]


def owns(entry: Draft, trainer: str, fleet: str) -> bool:
    """Whether ``entry`` is ``trainer``'s of ``fleet``: the same name in another fleet is
    another person."""
    return entry.trainer == trainer and entry.fleet == fleet


def trusted(entry: Entry, trainer: str, fleet: str, required: int) -> bool:
    """Whether the robot of ``trainer`` of ``fleet`` may carry ``entry`` out without feedback:
    their own entry always; another's once ``required`` other trainers confirmed it."""
    return owns(entry, trainer, fleet) or len(entry.confirmations) >= required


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


def entry_id(teaching: Draft) -> str:
    """SHA-256 of the normalized teaching in hex, cut to ID_LENGTH: never a '/'; the same for
    the same (command, formula, environment, trainer, fleet), whoever the robot or scope. The
    key is a JSON list, so no name can pass for two (names may hold any character)."""
    key = json.dumps(
        [
            normalize(teaching.command),
            teaching.formula,
            teaching.environment,
            teaching.trainer,
            teaching.fleet,
        ]
    )
    return _digest(key)


def legacy_id(teaching: Draft) -> str:
    """The id the teaching had before the fleet was part of it, without the fleet: an entry
    stored then keeps it (``Store.put`` counts a re-teaching on it)."""
    key = "\x1f".join(
        (normalize(teaching.command), teaching.formula, teaching.environment, teaching.trainer)
    )
    return _digest(key)


def _digest(key: str) -> str:
    return hashlib.sha256(key.encode()).hexdigest()[:ID_LENGTH]


def revision_order(revision: str) -> tuple[int, ...]:
    """Revisions compare as numbers: "12" (SQLite rowid) or "1734-3" (Redis stream id)."""
    return tuple(int(part) for part in revision.split("-"))


def canonical_formula(text: str) -> str:
    """The canonical printing of the formula's normal form: "F window & G !oven" and
    "G !oven & F window" are one teaching (``ling.gltl.formula.normal_form``)."""
    return str(normal_form(parse_field(text)))


def check_command(command: str) -> str:
    check_text("command", command)
    if not normalize(command):
        raise InvalidArgument("command", f"{quote(command)} has no words")
    return command.strip()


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
        raise InvalidArgument("fleet", "must not be empty for an entry shared with the fleet")
    return Draft(
        command=check_command(command),
        formula=canonical_formula(formula),
        environment=check_name("environment", environment, required=False),
        trainer=check_name("trainer", trainer, required=True),
        robot=check_id(robot, "robot") if robot else "",  # robot ids are parts of Zenoh keys
        fleet=check_name("fleet", fleet, required=False),
        scope=scope,
    )


def query(command: str, trainer: str, fleet: str, environment: str, k: int) -> Query:
    check_range("k", k, 1, MAX_MATCHES)
    return Query(
        command=check_command(command),
        trainer=check_name("trainer", trainer, required=True),
        fleet=check_name("fleet", fleet, required=False),
        environment=check_name("environment", environment, required=False),
        k=k,
    )
