"""Replaying the knowledge store at start, so that what the fleets taught reaches every replica.

A translator hears the knowledge changes on the bus only while it runs (``bus.py``). At start it
therefore lists every fleet's trusted entries (``ListTrusted``: shared and vouched for, as
``bus.backed`` requires of a change) and learns those its model has not learned yet, MAX_PAIRS
at a time and leaving half the learning queue to the bus, in the background: it serves all
the while, and ModelInfo says ``learning``. A
knowledge store that is not up yet is asked again until it answers; an entry that teaches
nothing is passed over with a warning.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Iterable

import grpc

from ling.errors import InvalidArgument, ResourceExhausted
from ling.gltl.formula import FormulaError, propositions
from ling.gltl.parser import parse
from ling.knowledge.v1 import knowledge_pb2
from ling.limits import MAX_LEARN_PENDING, MAX_PAGE, MAX_PAIRS
from ling_client import KnowledgeClient
from translator.engine import Translator, learned_key
from translator.served import ServedModel, Taught

log = logging.getLogger(__name__)
#: Seconds between two tries while the learning queue is full, and before the second try to
#: reach knowledge; each later try waits twice as long as the one before, up to RETRY_MAX_S.
RETRY_S, RETRY_MAX_S = 2.0, 60.0
_TRANSIENT = (grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.DEADLINE_EXCEEDED)


def taught_by(entry: knowledge_pb2.KnowledgeEntry) -> Taught | None:
    """The pair a knowledge entry teaches; None, with the reason logged, if its formula is bad."""
    try:
        formula = parse(entry.formula)
    except FormulaError as exc:
        log.warning("knowledge entry %s has a bad formula, not learned: %s", entry.id, exc)
        return None
    return entry.command, formula, sorted(propositions(formula))


def unlearned(entries: Iterable[knowledge_pb2.KnowledgeEntry], model: Translator) -> list[Taught]:
    """The pairs of ``entries`` that ``model`` has not learned and can learn, each once, in
    their order."""
    seen: set[tuple[str, str]] = set()
    pairs: list[Taught] = []
    for entry in entries:
        pair = taught_by(entry)
        if pair is None or model.knows(pair[0], pair[1]):
            continue
        key = learned_key(pair[0], pair[1])
        if key in seen:
            continue
        try:
            model.taught_pair(*pair)
        except InvalidArgument as exc:  # the store holds it, but it teaches nothing
            log.warning("knowledge entry %s not learned: %s", entry.id, exc.description)
            continue
        seen.add(key)
        pairs.append(pair)
    return pairs


def replay(knowledge: KnowledgeClient, served: ServedModel, stopped: threading.Event) -> None:
    """Queue what the knowledge store vouches for and the served model lacks."""
    entries = _trusted(knowledge, stopped)
    if entries is None:
        return
    pairs = unlearned(entries, served.current)
    log.info(
        "knowledge vouches for %d entries; learning the %d this model lacks",
        len(entries),
        len(pairs),
    )
    for start in range(0, len(pairs), MAX_PAIRS):
        batch = pairs[start : start + MAX_PAIRS]
        while not stopped.is_set():
            # Half the queue stays free for what the fleet shares meanwhile (bus.py).
            if served.pending + len(batch) <= MAX_LEARN_PENDING // 2:
                try:
                    served.learn(batch)
                    break
                except ResourceExhausted:  # the fleet taught much at the same time
                    pass
            stopped.wait(RETRY_S)
        if stopped.is_set():
            return
        log.info("replay: %d of %d pairs queued", start + len(batch), len(pairs))


def _trusted(
    knowledge: KnowledgeClient, stopped: threading.Event
) -> list[knowledge_pb2.KnowledgeEntry] | None:
    """Every trusted entry, asking again while knowledge is unreachable; None when stopped
    first or refused (the reason logged)."""
    wait = RETRY_S
    while True:
        try:
            return list(knowledge.trusted_entries(page_size=MAX_PAGE))
        except grpc.RpcError as exc:
            if exc.code() not in _TRANSIENT:
                why = (
                    "it is older than ListTrusted"
                    if exc.code() == grpc.StatusCode.UNIMPLEMENTED
                    else exc.details()
                )
                log.error(
                    "the knowledge store did not list its trusted entries, so what the fleets "
                    "taught before this start is not learned until the next: %s (%s)",
                    why,
                    exc.code().name,
                )
                return None
            log.warning(
                "knowledge is unreachable (%s): asking again in %.0f s", exc.details(), wait
            )
        if stopped.wait(wait):
            return None
        wait = min(2 * wait, RETRY_MAX_S)


def start(knowledge: KnowledgeClient, served: ServedModel) -> Callable[[], None]:
    """Replay in a thread; returns the function that stops it."""
    stopped = threading.Event()

    def run() -> None:
        try:
            replay(knowledge, served, stopped)
        except Exception:  # a thread's death is logged, never silent
            log.exception("the knowledge replay failed; the bus still teaches what it hears")

    thread = threading.Thread(target=run, name="translator-replay", daemon=True)
    thread.start()

    def stop() -> None:
        stopped.set()
        thread.join(timeout=10)

    return stop
