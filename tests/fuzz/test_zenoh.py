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


#: What the fuzzing found and left to the module's owner (issue 16), by key: the target fails
#: until it is fixed (then strict xfail fails: remove the entry).
KNOWN = {
    robot_key(ROBOT, "action"): "bug (robot_adapter.bridge): every refused ActionCommand's "
    "session_id is echoed whole, unbounded, in the robot's warning and in the result's reason "
    "(7 MB of log for 420 commands), and the robot's resident memory grows with each flood "
    "(87 -> 139 -> 173 -> 189 MB over three); session_id needs ling.limits.check_id at the bus "
    "edge and quote() in the messages",
}


@pytest.mark.parametrize(
    "target",
    [
        pytest.param(
            t,
            id=t.key,
            marks=[pytest.mark.xfail(strict=True, raises=AssertionError, reason=KNOWN[t.key])]
            if t.key in KNOWN
            else [],
        )
        for t in BUS
    ],
)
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
