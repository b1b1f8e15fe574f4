"""The Zenoh side of the contracts (docs/design.md, Messages): key expressions, sessions, messages.

Every service builds its keys here, so that a key has one spelling in the whole fleet (the
router's access control, ``ling.security.acl``, names the same keys), and opens its session
with ``open_session``: peer mode with multicast scouting off and no listener by default, or
whatever ``LING_ZENOH_*`` says (``ling.settings.BusConfig``: a Zenoh config file, overrides,
mode and endpoints). With the process's credentials the session runs mutual TLS only: ``tls/``
endpoints, the fleet's CA, the process's certificate on both sides of a link, so that the
router knows every session by its certificate's name. Payloads are serialized protobuf
(``application/protobuf``).

Messages go out through ``put``, ``publish``, ``ask`` and ``reply`` and come in through
``serve_channel``, so that each one is counted (``ling.metrics``, by the kind of its key) and
carries the trace context in its attachment (``ling.tracing``) in one place.
"""

from __future__ import annotations

import json
import logging
import threading
from collections.abc import Callable
from typing import TypeVar

import zenoh
from opentelemetry.trace import SpanKind

from ling import tracing
from ling.env import Action, Cell, Environment
from ling.limits import check_id
from ling.metrics import ZENOH_MESSAGES
from ling.robot.v1 import robot_pb2
from ling.security import pki
from ling.settings import BusConfig as BusConfig  # open_session takes one: callers find it here
from ling.settings import SettingsError
from ling.waiting import poll

PREFIX = "ling/v1"
CHANGES_KEY = f"{PREFIX}/knowledge/changes"  # every KnowledgeChange, from the replica that wrote it
TRANSLATE_KEY = f"{PREFIX}/translator/translate"  # the translator's queryable
METRICS_KEY = f"{PREFIX}/metrics"  # <service>/<instance>: each process's metrics, on query
TLS = "transport/link/tls"
T = TypeVar("T")
PROTOBUF = zenoh.Encoding.APPLICATION_PROTOBUF
RELIABLE = zenoh.CongestionControl.BLOCK  # commands and their results: never dropped


def robot_key(robot_id: str, topic: str) -> str:
    """``ling/v1/robot/<id>/<topic>``: state, action, result, env, camera."""
    check_id(robot_id)
    return f"{PREFIX}/robot/{robot_id}/{topic}"


def alive_key(service: str, instance: str) -> str:
    """The liveliness token of one service instance."""
    check_id(instance)
    return f"{PREFIX}/alive/{service}/{instance}"


def metrics_key(service: str, instance: str) -> str:
    """Where one service instance answers for its metrics: the twin of its liveliness token
    (``ling status`` asks each token's instance there; the router lets an exact key through)."""
    check_id(instance)
    return f"{METRICS_KEY}/{service}/{instance}"


def alive_keys(service: str) -> str:
    """The key expression of every instance's liveliness token of ``service``."""
    return f"{PREFIX}/alive/{service}/*"


def kind_of(key: str) -> str:
    """The kind of a key, a bounded label for metrics and span names: a robot's topic
    (``state``, ``action``...), or the part after the prefix (``knowledge``, ``translator``,
    ``alive``, ``metrics``)."""
    parts = str(key).split("/")
    if parts[:2] != PREFIX.split("/") or len(parts) < 3:
        return "other"
    if parts[2] == "robot" and len(parts) == 5:
        return parts[4]
    return {"knowledge": "changes", "translator": "translate"}.get(parts[2], parts[2])


def tls_settings(credentials: pki.Credentials) -> dict[str, object]:
    """The Zenoh settings of mutual TLS with ``credentials``, by key path: links are TLS only,
    each side shows its certificate and checks the other's against the fleet's CA, and a
    client checks that the router's certificate names the host it dialled."""
    ca, cert, key = (str(path) for path in (credentials.ca, credentials.cert, credentials.key))
    return {
        "transport/link/protocols": ["tls"],
        f"{TLS}/root_ca_certificate": ca,
        f"{TLS}/listen_certificate": cert,
        f"{TLS}/listen_private_key": key,
        f"{TLS}/connect_certificate": cert,
        f"{TLS}/connect_private_key": key,
        f"{TLS}/enable_mtls": True,
        f"{TLS}/verify_name_on_connect": True,
    }


def _endpoints(conf: zenoh.Config, side: str) -> list[str]:
    """The endpoints ``side`` (listen, connect) of ``conf`` has in its mode."""
    value = json.loads(conf.get_json(f"{side}/endpoints"))
    if isinstance(value, dict):  # one list per mode, as Zenoh's defaults have it
        value = value.get(json.loads(conf.get_json("mode")), [])
    found: list[str] = []
    for item in value:  # an item is an endpoint, or {"locators": [...]} of one client link
        found += item.get("locators", []) if isinstance(item, dict) else [item]
    return found


def _check_tls(conf: zenoh.Config, bus: BusConfig) -> None:
    """SettingsError naming the variable when an endpoint is not ``tls/``."""
    for side, given in (("listen", bus.listen), ("connect", bus.connect)):
        plain = [e for e in _endpoints(conf, side) if not e.startswith("tls/")]
        if not plain:
            continue
        if given:
            variable = f"LING_ZENOH_{side.upper()}"
        elif any(key == f"{side}/endpoints" for key, _ in bus.config_override):
            variable = "LING_ZENOH_CONFIG_OVERRIDE"
        else:
            variable = f"LING_ZENOH_CONFIG ({bus.config})"
        raise SettingsError(
            f"{variable}: {plain[0]} is not a tls/ endpoint; the bus runs mutual TLS "
            "(plain TCP only with LING_INSECURE=true)"
        )


def zenoh_config(bus: BusConfig, credentials: pki.Credentials | None) -> zenoh.Config:
    """The Zenoh config of ``bus``: the file or our defaults, the overrides, then the
    mode and endpoints that were set (rmw_zenoh's config URI plus override, in our variables);
    mutual TLS with ``credentials``, plain TCP without (insecure). SettingsError when an
    endpoint does not fit."""
    if bus.config is not None:
        conf = zenoh.Config.from_file(bus.config)
    else:
        conf = zenoh.Config()
        conf.insert_json5("mode", json.dumps(bus.mode))
        conf.insert_json5("scouting/multicast/enabled", "false")
        conf.insert_json5("listen/endpoints", "[]")  # Zenoh's peer would listen everywhere
    for key, value in bus.config_override:
        conf.insert_json5(key, value)
    if "mode" in bus.model_fields_set:
        conf.insert_json5("mode", json.dumps(bus.mode))
    if bus.listen:
        conf.insert_json5("listen/endpoints", json.dumps(list(bus.listen)))
    if bus.connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(bus.connect)))
    if credentials is not None:
        _check_tls(conf, bus)
        for key, setting in tls_settings(credentials).items():
            conf.insert_json5(key, json.dumps(setting))
    return conf


def open_session(bus: BusConfig, credentials: pki.Credentials | None) -> zenoh.Session:
    """A session on the bus: over mutual TLS as the owner of ``credentials``; None is
    insecure (plain TCP, anyone may join)."""
    return zenoh.open(zenoh_config(bus, credentials))


def check_session(session: zenoh.Session, bus: BusConfig) -> None:
    """Raise when ``session`` is closed, or when it should be connected (a client, or a peer
    with endpoints to connect to) and reaches no router or peer: a health check."""
    if session.is_closed():
        raise ConnectionError("the Zenoh session is closed")
    if not (bus.connect or bus.mode == "client"):
        return
    if not (list(session.info.routers_zid()) or list(session.info.peers_zid())):
        raise ConnectionError(f"connected to none of {', '.join(bus.connect) or 'the routers'}")


def _sending(key: str) -> bytes | None:
    """Count one message out on ``key``; the attachment that carries the current trace on, or
    None outside a trace (a heartbeat or a scrape starts none). A message is no span of its
    own: the work it causes on the other side is (``robot execute``), a step of the same trace,
    which keeps a traced step at two spans (docs/observability.md)."""
    ZENOH_MESSAGES.labels("out", kind_of(key)).inc()
    return tracing.attachment()


def put(session: zenoh.Session, key: str, payload: bytes) -> None:
    """Put protobuf ``payload`` on ``key``, counted, with the trace context attached: a
    command, which waits for room on a congested link rather than be dropped (BLOCK)."""
    session.put(
        key, payload, encoding=PROTOBUF, attachment=_sending(key), congestion_control=RELIABLE
    )


def publish(publisher: zenoh.Publisher, payload: bytes) -> None:
    """``put`` through a declared publisher (its key and encoding)."""
    publisher.put(payload, attachment=_sending(str(publisher.key_expr)))


def reply(
    query: zenoh.Query, key: str, payload: bytes, encoding: zenoh.Encoding = PROTOBUF
) -> None:
    """Answer ``query`` on ``key``, the queryable's own (never the query's, which the asker
    chose), counted, with the trace context attached."""
    query.reply(key, payload, encoding=encoding, attachment=_sending(key))


def ask(
    session: zenoh.Session, key: str, payload: bytes = b"", timeout: float = 10.0
) -> zenoh.Reply | None:
    """The first reply to a query on ``key``, or None after ``timeout`` s.

    Asks again until the deadline: a peer that just joined, or a session opened a moment ago,
    may not be routed yet, and a query then gets no reply at all (at once, when no route).
    """

    def attempt(left: float) -> zenoh.Reply | None:
        wait = min(1.0, max(left, 0.01))
        replies = session.get(key, payload=payload, timeout=wait, attachment=_sending(key))
        for answer in replies:
            if answer.err is not None and answer.err.payload.to_bytes() == b"Timeout":
                continue  # Zenoh's own: a route that led to no answer in time
            ZENOH_MESSAGES.labels("in", kind_of(key)).inc()
            return answer
        return None

    if not tracing.in_trace():
        return poll(attempt, timeout, interval=0.05)
    attributes = {"messaging.system": "zenoh", "messaging.destination.name": key}
    with tracing.span(f"query {kind_of(key)}", SpanKind.CLIENT, attributes=attributes):
        return poll(attempt, timeout, interval=0.05)


def serve_channel(
    channel: zenoh.Handler[T], handle: Callable[[T], None], where: str, log: logging.Logger
) -> threading.Thread:
    """Handle every item of a Zenoh FIFO channel on a thread of its own, until undeclared.

    Zenoh callbacks must not block, so declarations use channels and this reads them; an item
    that fails to handle is logged and the loop goes on. Each item is counted and handled in
    the trace its attachment carries, if any (junk there is ignored): a query's answer as a
    SERVER span ``answer <kind>``, a published message in its sender's context, no span of its
    own (the work it causes makes one where it is done).
    """
    kind = kind_of(where)
    received = ZENOH_MESSAGES.labels("in", kind)
    attributes = {"messaging.system": "zenoh", "messaging.destination.name": where}

    def loop() -> None:
        while True:
            try:
                item = channel.recv()
            except zenoh.ZError:
                return  # undeclared, or the session closed
            received.inc()
            try:
                attached = getattr(item, "attachment", None)
                parent = tracing.from_attachment(None if attached is None else attached.to_bytes())
                if parent is not None and isinstance(item, zenoh.Query):
                    with tracing.span(f"answer {kind}", SpanKind.SERVER, parent, attributes):
                        handle(item)
                else:
                    with tracing.continued(parent):
                        handle(item)
            except Exception:
                log.exception("while handling a message on %s", where)

    thread = threading.Thread(target=loop, name=f"zenoh-{where}", daemon=True)
    thread.start()
    return thread


# --- message conversions ---------------------------------------------------------------------

_TO_PROTO: dict[Action, int] = {
    Action.UP: robot_pb2.ACTION_UP,
    Action.RIGHT: robot_pb2.ACTION_RIGHT,
    Action.DOWN: robot_pb2.ACTION_DOWN,
    Action.LEFT: robot_pb2.ACTION_LEFT,
    Action.STAY: robot_pb2.ACTION_STAY,
}
_FROM_PROTO: dict[int, Action] = {v: k for k, v in _TO_PROTO.items()}


def action_to_proto(action: Action) -> int:
    return _TO_PROTO[action]


def action_from_proto(value: int) -> Action | None:
    """The grid action of a protobuf enum value, or None for unspecified and unknown values."""
    return _FROM_PROTO.get(value)


def cell_to_proto(cell: Cell) -> robot_pb2.Cell:
    return robot_pb2.Cell(x=cell[0], y=cell[1])


def environment_to_proto(env: Environment) -> robot_pb2.Environment:
    return robot_pb2.Environment(
        name=env.name,
        width=env.width,
        height=env.height,
        cell_width_m=env.cell_size[0],
        cell_depth_m=env.cell_size[1],
        continuation=env.continuation,
        propositions=[
            robot_pb2.Proposition(name=name, cells=[cell_to_proto(c) for c in sorted(cells)])
            for name, cells in sorted(env.propositions.items())
        ],
    )


def environment_from_proto(message: robot_pb2.Environment) -> Environment:
    return Environment(
        name=message.name,
        width=message.width,
        height=message.height,
        cell_size=(message.cell_width_m, message.cell_depth_m),
        continuation=message.continuation,
        propositions={p.name: frozenset((c.x, c.y) for c in p.cells) for p in message.propositions},
    )
