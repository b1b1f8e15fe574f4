"""Which robots are on the bus, by their liveliness tokens (``ling/v1/alive/robot-adapter/<id>``):
one liveliness subscriber, with history, for all the robots of the learner.

``here(robot, timeout)``: whether the robot's token is heard within ``timeout``, which StartTask
asks before it teaches a robot (one that does not exist costs a bounded wait and leaves nothing
behind). The robots heard are those whose tokens are on the bus now: each goes with its token.

A robot counts as away from the moment its token goes, or, first asked about while its token
is not heard (a session resumed before its robot came back, or before the history arrived),
until it is heard. Departures are kept only for the robots someone asks about (``departure``,
until ``forget``: the robots of running sessions), so that the coming and going of other tokens
leaves nothing behind. Until ``follow``, every robot counts as present.

``departure(robot)`` is a future that completes, with why, when the robot goes: a session waits
for its command's result or for that, whichever comes first, and so pauses at once rather than
after the robot timeout. Listeners hear the robot's id after every change, on the subscriber's
own thread (never in a Zenoh callback).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future

import zenoh

from ling.bus import alive_keys, serve_channel
from ling.security.pki import ROBOT

log = logging.getLogger(__name__)


class Presence:
    """Until ``follow``, every robot counts as present."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._changed = threading.Condition(self._lock)
        self._here: set[str] = set()  # the robots whose tokens are heard now
        self._departures: dict[str, Future[str]] = {}  # pending: present; done: away
        self._listeners: list[Callable[[str], None]] = []
        self._subscriber: zenoh.Subscriber[zenoh.Handler[zenoh.Sample]] | None = None

    def follow(self, session: zenoh.Session) -> None:
        """Follow the robots' tokens on ``session`` until ``close``."""
        key = alive_keys(ROBOT)
        self._subscriber = session.liveliness().declare_subscriber(key, history=True)
        serve_channel(self._subscriber.handler, self._on_sample, key, log)

    def close(self) -> None:
        if self._subscriber is not None:
            self._subscriber.undeclare()

    def listen(self, listener: Callable[[str], None]) -> None:
        """Call ``listener(robot_id)`` after each change of a robot's presence."""
        with self._lock:
            self._listeners.append(listener)

    def departure(self, robot_id: str) -> Future[str]:
        """Done, with why, once the robot is away; a new one after each return."""
        with self._lock:
            departure = self._departures.get(robot_id)
            if departure is None:
                departure = self._departures[robot_id] = Future()
                if self._subscriber is not None and robot_id not in self._here:
                    departure.set_result(
                        f"robot {robot_id} is not on the bus (no liveliness token of it is "
                        "heard): paused until it is"
                    )
            return departure

    def count(self) -> int:
        """How many robots' tokens are heard now."""
        with self._lock:
            return len(self._here)

    def forget(self, robot_id: str) -> None:
        """No session asks about the robot any more: its departures are not kept."""
        with self._lock:
            self._departures.pop(robot_id, None)

    def here(self, robot_id: str, timeout: float) -> bool:
        """Whether the robot's token is heard within ``timeout`` s (at once: True, when the
        presence follows no bus)."""
        with self._changed:
            if self._subscriber is None:
                return True
            return self._changed.wait_for(lambda: robot_id in self._here, timeout)

    def away(self, robot_id: str) -> str:
        """Why the robot is away; empty when it is present."""
        departure = self.departure(robot_id)
        return departure.result() if departure.done() else ""

    def heard(self, robot_id: str, alive: bool) -> None:
        """The robot's token came (``alive``) or went."""
        with self._changed:
            if alive:
                self._here.add(robot_id)
            else:
                self._here.discard(robot_id)
            self._changed.notify_all()
            departure = self._departures.get(robot_id)
            if departure is None or departure.done() != alive:
                return  # nobody asked about it, or no change
            if alive:
                self._departures[robot_id] = Future()
            else:
                departure.set_result(
                    f"robot {robot_id} left the bus at {time.strftime('%H:%M:%S')} (its "
                    "liveliness token went): paused until it is back"
                )
            listeners = list(self._listeners)
        for listener in listeners:
            listener(robot_id)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        robot_id = str(sample.key_expr).rsplit("/", 1)[-1]
        self.heard(robot_id, sample.kind == zenoh.SampleKind.PUT)
