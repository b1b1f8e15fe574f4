"""The Zenoh side of the contracts (docs/design.md, Messages): key expressions, sessions, messages.

Every service builds its keys here, so that a key has one spelling in the whole fleet, and
opens its session with ``open_session``: peer mode with multicast scouting off by default, or
whatever ``LING_ZENOH_*`` says (``ling.settings.BusConfig``: a Zenoh config file, overrides,
mode and endpoints). Payloads are serialized protobuf (``application/protobuf``).
"""

from __future__ import annotations

import json
import logging
import threading
from collections.abc import Callable
from typing import TypeVar

import zenoh

from ling.env import Action, Cell, Environment
from ling.limits import check_id
from ling.robot.v1 import robot_pb2
from ling.settings import BusConfig as BusConfig  # open_session takes one: callers find it here
from ling.waiting import poll

PREFIX = "ling/v1"
CHANGES_KEY = f"{PREFIX}/knowledge/changes"  # every KnowledgeChange, from the replica that wrote it
T = TypeVar("T")
PROTOBUF = zenoh.Encoding.APPLICATION_PROTOBUF


def robot_key(robot_id: str, topic: str) -> str:
    """``ling/v1/robot/<id>/<topic>``: state, action, result, env, camera."""
    check_id(robot_id)
    return f"{PREFIX}/robot/{robot_id}/{topic}"


def alive_key(service: str, instance: str) -> str:
    """The liveliness token of one service instance."""
    check_id(instance)
    return f"{PREFIX}/alive/{service}/{instance}"


def zenoh_config(bus: BusConfig) -> zenoh.Config:
    """The Zenoh config of ``bus``: the file or our defaults, the overrides, then the
    mode and endpoints that were set (rmw_zenoh's config URI plus override, in our variables).
    """
    if bus.config is not None:
        conf = zenoh.Config.from_file(bus.config)
    else:
        conf = zenoh.Config()
        conf.insert_json5("mode", json.dumps(bus.mode))
        conf.insert_json5("scouting/multicast/enabled", "false")
    for key, value in bus.config_override:
        conf.insert_json5(key, value)
    if "mode" in bus.model_fields_set:
        conf.insert_json5("mode", json.dumps(bus.mode))
    if bus.listen:
        conf.insert_json5("listen/endpoints", json.dumps(list(bus.listen)))
    if bus.connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(bus.connect)))
    return conf


def open_session(bus: BusConfig) -> zenoh.Session:
    return zenoh.open(zenoh_config(bus))


def ask(
    session: zenoh.Session, key: str, payload: bytes = b"", timeout: float = 10.0
) -> zenoh.Reply | None:
    """The first reply to a query on ``key``, or None after ``timeout`` s.

    Asks again until the deadline: a peer that just joined, or a session opened a moment ago,
    may not be routed yet, and a query then gets no reply at all (at once, when no route).
    """

    def attempt(left: float) -> zenoh.Reply | None:
        for reply in session.get(key, payload=payload, timeout=min(1.0, max(left, 0.01))):
            if reply.err is not None and reply.err.payload.to_bytes() == b"Timeout":
                continue  # Zenoh's own: a route that led to no answer in time
            return reply
        return None

    return poll(attempt, timeout, interval=0.05)


def serve_channel(
    channel: zenoh.Handler[T], handle: Callable[[T], None], where: str, log: logging.Logger
) -> threading.Thread:
    """Handle every item of a Zenoh FIFO channel on a thread of its own, until undeclared.

    Zenoh callbacks must not block, so declarations use channels and this reads them; an item
    that fails to handle is logged and the loop goes on.
    """

    def loop() -> None:
        while True:
            try:
                item = channel.recv()
            except zenoh.ZError:
                return  # undeclared, or the session closed
            try:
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
