"""Every limit a request (and a setting with the same range) is held to, declared once.

The servicers check requests with the functions below, which raise ``InvalidArgument`` naming
the field and what it may be; the settings check their ranges against the same constants; the
proto comments name the constant each field is held to. A limit changes here and nowhere else.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TypeVar

from ling.errors import InvalidArgument, quote

N = TypeVar("N", int, float)

#: Characters of a command, a feedback text, a text to translate or to learn, one example.
MAX_TEXT = 1_000
#: Characters of a name or an id: trainer, robot, fleet, environment, entry, instance.
MAX_NAME = 200
#: Characters of a session id: its robot's id, '-' and 8 hex digits (``learner.manager``).
MAX_SESSION_ID = MAX_NAME + 9
#: Characters an id may not contain: each would change the Zenoh key expressions it is part of.
ID_FORBIDDEN = "/*$?#"
#: Praise examples, and blame examples, a trainer gives at the start of a session.
MAX_EXAMPLES = 10
#: Propositions one translation may use.
MAX_PROPOSITIONS = 100
#: Pairs one Learn request teaches.
MAX_PAIRS = 100
#: Formulas the translator proposes for one text (its top_k; the learner's top_p and top_q).
MAX_CANDIDATES = 20
#: Matches one knowledge lookup returns (its k; the learner's top_k).
MAX_MATCHES = 50
#: Entries of one page of a knowledge listing: when none is asked for, and at most.
DEFAULT_PAGE = 100
MAX_PAGE = 1_000
#: Trainers who may confirm one shared knowledge entry (and confirmations a fleet may require).
MAX_CONFIRMATIONS = 100
#: Seconds a session pauses after each action, for the trainer to judge it.
MAX_STEP_SECONDS = 60.0
#: The largest size of one numeric feedback signal: a trainer's +1 or -1, a little stronger at
#: most, so that no one signal outweighs every later one.
MAX_FEEDBACK = 10.0
#: Seconds a client may say its feedback waited before it was sent (FeedbackRequest.age).
MAX_FEEDBACK_AGE = 60.0
#: Taught pairs a translator holds waiting to be learned (each fine-tuning takes seconds): a
#: Learn beyond them is refused at once rather than queued without end.
MAX_LEARN_PENDING = 1_000
#: Characters of a formula's text; nodes and nesting depth of a formula.
MAX_FORMULA_TEXT = 4_000
MAX_NODES = 200
MAX_DEPTH = 40
#: How far one action command's sequence number may jump past the last one a robot accepted of
#: its session (from 0 for a session the robot does not count): a learner numbers its commands
#: one by one, and skips a few only when commands are lost; a forged number can move the count
#: by this much at most, never to the end of the range.
MAX_SEQUENCE_GAP = 100
#: The largest sequence number an ActionCommand can carry (a uint64).
MAX_SEQUENCE = 2**64 - 1
#: Seconds the learner listens for a robot's liveliness token (``ling.bus.alive_key``) before a
#: StartTask of it is NOT_FOUND: a robot on the bus is heard within milliseconds, also by a
#: learner that joined a moment ago (it listens with history); one that is not costs the caller
#: this long, and nothing stays behind.
ROBOT_PRESENCE_SECONDS = 2.0
#: Sessions one trainer may have running on a learner at once (LING_LEARNER_TRAINER_SESSIONS,
#: at most this).
MAX_TRAINER_SESSIONS = 16
#: Entries one trainer of a fleet may hold in knowledge, whatever the backend
#: (LING_KNOWLEDGE_TRAINER_ENTRIES, at most this); counting a put again takes none.
MAX_TRAINER_ENTRIES = 10_000

# --- what one gRPC server holds at once (``ling.admission``; LING_GRPC_* settings) -----------

#: Worker threads one server keeps for unary calls, each call on one of its own.
GRPC_WORKERS = 8
#: Streams one server holds open at once (a streaming call holds a worker while it lasts; these
#: workers come on top of GRPC_WORKERS, so that streams never hold more than these and the
#: unary calls always have GRPC_WORKERS; a unary call may also run on a stream's idle worker).
GRPC_STREAMS = 32
#: Streams one caller (a principal; the peer's address on an insecure fleet) may hold open.
GRPC_STREAMS_PER_CALLER = 8
#: Calls that may wait for a worker; one more is refused at once (RESOURCE_EXHAUSTED).
GRPC_QUEUE = 64
#: The most an operator may set each of the above to.
MAX_GRPC_CALLS = 10_000

#: Seconds one Redis command, or a connection to Redis, may take (``RedisTarget.options``): a
#: Redis that vanished is then UNAVAILABLE and NOT_SERVING, never a hang. Longer than any
#: blocking read of ours (knowledge's change feed blocks 0.25 s at a time).
REDIS_TIMEOUT_S = 5.0

# --- how often a service checks itself (``ling.checks``; LING_HEALTH_* settings) --------------

#: Seconds between two rounds of a service's health checks.
HEALTH_INTERVAL_S = 5.0
#: Seconds one health check may take before it counts as failed.
HEALTH_TIMEOUT_S = 3.0
#: The longest interval or timeout an operator may set.
MAX_HEALTH_S = 600.0


def check_text(field: str, value: str) -> str:
    """A text that says something, at most MAX_TEXT characters."""
    if not value.strip():
        raise InvalidArgument(field, "must not be empty")
    if len(value) > MAX_TEXT:
        raise InvalidArgument(
            field, f"has {len(value):,} characters; at most {MAX_TEXT:,} are allowed"
        )
    return value


def check_name(field: str, value: str, *, required: bool, limit: int = MAX_NAME) -> str:
    """A name of at most ``limit`` characters; empty only when not ``required``."""
    if required and not value.strip():
        raise InvalidArgument(field, "must not be empty")
    if len(value) > limit:
        raise InvalidArgument(field, f"has {len(value):,} characters; at most {limit} are allowed")
    return value


def check_id(value: str, field: str = "id") -> str:
    """An id: a name that can be part of a Zenoh key (none of ID_FORBIDDEN)."""
    check_name(field, value, required=True)
    if any(c in value for c in ID_FORBIDDEN):
        raise InvalidArgument(
            field, f"must not contain any of {' '.join(ID_FORBIDDEN)}: {quote(value)}"
        )
    return value


def check_range(field: str, value: N, low: N, high: N) -> N:
    """A number in [low, high] (never NaN: it compares false)."""
    if not low <= value <= high:
        raise InvalidArgument(field, f"must lie in [{low:g}, {high:g}], not {value:g}")
    return value


def check_count(field: str, values: Sequence[object], limit: int) -> None:
    """At most ``limit`` values in a repeated field."""
    if len(values) > limit:
        raise InvalidArgument(field, f"has {len(values):,} values; at most {limit} are allowed")


def check_texts(field: str, values: Sequence[str], limit: int) -> tuple[str, ...]:
    """A repeated text field (praise or blame examples): at most ``limit`` texts, each one
    ``check_text``."""
    check_count(field, values, limit)
    return tuple(check_text(f"{field}[{i}]", value) for i, value in enumerate(values))
