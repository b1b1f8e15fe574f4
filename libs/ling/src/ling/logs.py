"""One logging setup for every service: text or JSON lines, with the fields of the context.

Every line names the ``service``; ``log_context`` adds ``robot_id``, ``session_id`` and
``trainer`` to the lines logged inside it (a context variable: a thread starts without one, so
a thread that works for a session enters its context first). Fields of the whole process, such
as the robot of a robot adapter, are given to ``setup_logging``. A line logged inside a traced
span carries its ``trace_id`` and ``span_id`` (``ling.tracing``), which lead to the trace.
Zenoh's own log goes to standard output as ``RUST_LOG`` says, errors only when it is unset.
"""

from __future__ import annotations

import json
import logging
import sys
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from contextvars import ContextVar
from datetime import UTC, datetime
from typing import Literal

import zenoh

try:  # the router's image runs Zenoh alone (ling.router): no traces there, and no ids
    from ling.tracing import ids as trace_ids
except ModuleNotFoundError as missing:  # only OpenTelemetry's or grpc's absence, never a bug
    if (missing.name or "").partition(".")[0] not in {"opentelemetry", "grpc"}:
        raise

    def trace_ids() -> tuple[str, str] | None:
        return None


FIELDS = ("robot_id", "session_id", "trainer")
_context: ContextVar[Mapping[str, str] | None] = ContextVar("ling_log_context", default=None)
_zenoh_log_started = False


@contextmanager
def log_context(**fields: str) -> Iterator[None]:
    """Lines logged inside carry ``fields`` (some of ``FIELDS``) besides the outer ones."""
    unknown = set(fields) - set(FIELDS)
    if unknown:
        raise ValueError(f"unknown log fields {sorted(unknown)}: use {', '.join(FIELDS)}")
    token = _context.set({**(_context.get() or {}), **fields})
    try:
        yield
    finally:
        _context.reset(token)


class _Fields(logging.Filter):
    """Puts the service, the process's fields and the context's on every record."""

    def __init__(self, service: str, fields: Mapping[str, str]) -> None:
        super().__init__()
        self.fields = {"service": service, **fields}

    def filter(self, record: logging.LogRecord) -> bool:
        fields = {**self.fields, **(_context.get() or {})}
        traced = trace_ids()
        if traced is not None:
            fields["trace_id"], fields["span_id"] = traced
        record.ling_fields = fields
        return True


class JsonFormatter(logging.Formatter):
    """One JSON object per line: time, level, logger, message, the fields, any exception."""

    def format(self, record: logging.LogRecord) -> str:
        line: dict[str, object] = {
            "time": datetime.fromtimestamp(record.created, UTC).isoformat(timespec="milliseconds"),
            "level": record.levelname,
            "logger": record.name,
            "message": record.getMessage(),
            **getattr(record, "ling_fields", {}),
        }
        if record.exc_info:
            line["exception"] = self.formatException(record.exc_info)
        return json.dumps(line, ensure_ascii=False)


class TextFormatter(logging.Formatter):
    """``time LEVEL service [field=value ...] logger: message`` for a terminal."""

    def __init__(self) -> None:
        super().__init__("%(asctime)s %(levelname)s %(ling_prefix)s%(name)s: %(message)s")

    def format(self, record: logging.LogRecord) -> str:
        fields = dict(getattr(record, "ling_fields", {}))
        service = fields.pop("service", "")
        extra = " ".join(f"{k}={v}" for k, v in fields.items())
        record.ling_prefix = f"{service} [{extra}] " if extra else f"{service} "
        return super().format(record)


def setup_logging(
    service: str,
    level: str = "INFO",
    style: Literal["text", "json"] = "text",
    fields: Mapping[str, str] | None = None,
) -> None:
    """The root logger writes to standard error in ``style``; Zenoh's log starts as well."""
    global _zenoh_log_started
    handler = logging.StreamHandler(sys.stderr)
    handler.addFilter(_Fields(service, fields or {}))
    handler.setFormatter(JsonFormatter() if style == "json" else TextFormatter())
    logging.basicConfig(level=level, handlers=[handler], force=True)
    if not _zenoh_log_started:  # Zenoh's logger can be set once per process
        zenoh.init_log_from_env_or("error")
        _zenoh_log_started = True
