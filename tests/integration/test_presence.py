"""The learner's following of robots' liveliness tokens, over a real router: a robot's token
going completes its departure at once, its return starts a new one, the listener hears both,
the tokens of robots nobody asked about leave nothing behind, and closing ends its thread."""

from __future__ import annotations

import threading

import zenoh

from learner.presence import Presence
from ling.bus import alive_key
from ling.waiting import wait_until


def following() -> bool:
    """Whether a presence's thread reads the robots' tokens."""
    return any(t.name == "zenoh-ling/v1/alive/robot-adapter/*" for t in threading.enumerate())


def test_a_robots_token_going_and_coming_back_is_heard(
    server_session: zenoh.Session, client_session: zenoh.Session
) -> None:
    presence = Presence()
    heard: list[str] = []
    changed = threading.Event()

    def listener(robot_id: str) -> None:
        heard.append(robot_id)
        changed.set()

    presence.listen(listener)
    presence.follow(client_session)
    assert following()
    try:
        token = server_session.liveliness().declare_token(alive_key("robot-adapter", "kuri-7"))
        assert presence.here("kuri-7", 5)  # StartTask's question
        departure = presence.departure("kuri-7")  # a session's robot: asked about
        assert presence.away("kuri-7") == ""
        stranger = server_session.liveliness().declare_token(alive_key("robot-adapter", "kuri-8"))
        stranger.undeclare()
        token.undeclare()
        assert departure.result(timeout=5).startswith("robot kuri-7 left the bus")
        assert "left the bus" in presence.away("kuri-7")
        assert changed.wait(5) and heard == ["kuri-7"]
        changed.clear()
        token = server_session.liveliness().declare_token(alive_key("robot-adapter", "kuri-7"))
        assert changed.wait(5) and heard == ["kuri-7", "kuri-7"]
        assert presence.away("kuri-7") == "" and not presence.departure("kuri-7").done()
        assert set(presence._departures) == {"kuri-7"}  # kuri-8's coming and going: nothing
        token.undeclare()
        assert wait_until(lambda: bool(presence.away("kuri-7")), 5, interval=0.01)
        assert not presence.here("kuri-8", 0.1)
        assert "not on the bus" in presence.away("kuri-8")  # gone before it was asked about
        presence.forget("kuri-8")
        assert set(presence._departures) == {"kuri-7"}
    finally:
        presence.close()
    assert wait_until(lambda: not following(), 5, interval=0.01)  # closed: its thread ends
