"""Every Zenoh key the services listen on, fuzzed with random bytes and mutated messages
(tests/fuzz), sent by an identity the router's access control lets send there.

A queryable answers every query, with a reply or an error reply, before the tier's deadline
(never silence: a caller would wait its whole timeout); a subscriber takes whatever is put,
and the fleet's checks (conftest.FuzzFleet.check) hold after the flood has been handled.
"""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from ling.bus import robot_key
from ling.robot.v1 import robot_pb2
from ling.security import acl
from ling.waiting import poll

from .conftest import BUS, DEADLINE, ROBOT, BusTarget, FuzzFleet, share
from .messages import payloads

pytestmark = [pytest.mark.slow, pytest.mark.fuzz]

#: Seconds a service's log must stay still before the flood counts as handled.
QUIET = 1.0


def settled(fuzz_fleet: FuzzFleet) -> None:
    """Wait until no service has logged for QUIET s: what was put has been handled."""
    last = fuzz_fleet.offsets()

    def still(_: float) -> bool | None:
        nonlocal last
        now = fuzz_fleet.offsets()
        quiet, last = now == last, now
        return True if quiet else None

    assert poll(still, 60, interval=QUIET), "the fleet kept logging for a minute"


@pytest.mark.parametrize("target", BUS, ids=[t.key for t in BUS])
def test_every_key_takes_every_payload(fuzz_fleet: FuzzFleet, target: BusTarget) -> None:
    drawn = st.binary(max_size=4096)  # what a queryable that reads no payload is sent
    if target.descriptor is not None:
        seeds = fuzz_fleet.seeds.get(target.descriptor.full_name, [])
        drawn = payloads(target.descriptor, seeds)
    inputs = share(target.key)
    before, offsets = fuzz_fleet.sent[target.key], fuzz_fleet.offsets()
    with fuzz_fleet.bus(target.identity) as session:
        publisher = None if target.query else session.declare_publisher(target.key)

        @inputs
        @given(drawn)
        def taken(data: bytes) -> None:
            fuzz_fleet.sent[target.key] += 1
            if publisher is not None:
                publisher.put(data)
                return
            replies = list(session.get(target.key, payload=data, timeout=DEADLINE))
            assert replies, f"no reply on {target.key} within {DEADLINE} s"
            for reply in replies:
                if reply.err is not None:
                    assert reply.err.payload.to_bytes() != b"Timeout", "the queryable hung"

        taken()
        if publisher is not None:
            publisher.undeclare()
    assert fuzz_fleet.sent[target.key] - before >= inputs.max_examples
    fuzz_fleet.fuzzed.add(target.key)
    settled(fuzz_fleet)
    fuzz_fleet.check(offsets)


def test_a_refused_command_quotes_its_session_id(fuzz_fleet: FuzzFleet) -> None:
    robot = next(w for w in fuzz_fleet.watched if w.name == f"robot-adapter/{ROBOT}")
    session_id = "s" * 65_536
    command = robot_pb2.ActionCommand(
        robot_id=ROBOT, action=robot_pb2.ACTION_STAY, sequence=0, session_id=session_id
    )  # sequence 0 is never above the last: refused
    offset = robot.log.stat().st_size

    def refused(_: float) -> str | None:
        session.put(robot_key(ROBOT, "action"), command.SerializeToString())
        logged = robot.since(offset)
        return logged if "refused seq 0" in logged else None

    with fuzz_fleet.bus(acl.LEARNER) as session:
        logged = poll(refused, DEADLINE, interval=0.5)
    assert logged is not None, f"{ROBOT} never refused the command"
    assert session_id not in logged, "the robot logged the whole session id"
