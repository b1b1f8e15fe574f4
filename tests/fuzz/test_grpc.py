"""Every gRPC method of every service, fuzzed with random and mutated requests (tests/fuzz).

A method answers every request that parses with OK or a code its domain refuses with
(docs/errors.md): never INTERNAL or UNKNOWN (a bug), never DEADLINE_EXCEEDED from the client's
deadline (a hang), never RESOURCE_EXHAUSTED from gRPC itself (an answer too big to send). A
request that does not parse at all is ``test_an_undecodable_request``'s.
"""

from __future__ import annotations

from functools import partial

import grpc
import pytest
from google.protobuf.descriptor import MethodDescriptor
from hypothesis import given
from hypothesis import strategies as st

from .conftest import CALLERS, METHODS, FuzzFleet, method_path, share
from .messages import decodes, payloads

pytestmark = [pytest.mark.slow, pytest.mark.fuzz]

#: What a domain may refuse with (ling.status.CODES), and CANCELLED: a stream that stayed open
#: until the tier cancelled it.
REFUSALS = {
    grpc.StatusCode.INVALID_ARGUMENT,
    grpc.StatusCode.NOT_FOUND,
    grpc.StatusCode.PERMISSION_DENIED,
    grpc.StatusCode.FAILED_PRECONDITION,
    grpc.StatusCode.ABORTED,
    grpc.StatusCode.RESOURCE_EXHAUSTED,
    grpc.StatusCode.UNAVAILABLE,
    grpc.StatusCode.DEADLINE_EXCEEDED,
    grpc.StatusCode.CANCELLED,
}
#: Wire bytes no message parses: a field cut short, a tag cut short, a varint without an end.
UNDECODABLE = (b"\x0a\x05ab", b"\x08", b"\xff\xff\xff")
#: What gRPC itself says when a call ran out of time or an answer was too big to send.
TRANSPORT = ("Deadline Exceeded", "metadata", "larger than max")


def refused_well(code: grpc.StatusCode, details: str) -> bool:
    """OK, or a domain's refusal; never a bug's, a hang's or gRPC's own."""
    if code == grpc.StatusCode.OK:
        return True
    return code in REFUSALS and not any(words in details for words in TRANSPORT)


@pytest.mark.parametrize("method", METHODS, ids=method_path)
def test_every_method_answers_every_request(
    fuzz_fleet: FuzzFleet, method: MethodDescriptor
) -> None:
    request, target = method.input_type, method_path(method)
    seeds = fuzz_fleet.seeds.get(request.full_name, [])
    inputs = share(target)
    before, offsets = fuzz_fleet.sent[target], fuzz_fleet.offsets()

    @inputs
    @given(payloads(request, seeds).filter(partial(decodes, request)), st.sampled_from(CALLERS))
    def answers(data: bytes, caller: str) -> None:
        code, details = fuzz_fleet.call(method, data, caller)
        assert refused_well(code, details), f"{code.name}: {details}"

    answers()
    assert fuzz_fleet.sent[target] - before >= inputs.max_examples
    fuzz_fleet.fuzzed.add(target)
    fuzz_fleet.check(offsets)


@pytest.mark.parametrize("method", METHODS, ids=method_path)
def test_an_undecodable_request_is_refused_as_invalid(
    fuzz_fleet: FuzzFleet, method: MethodDescriptor
) -> None:
    offsets = fuzz_fleet.offsets()
    try:
        for data in UNDECODABLE:
            assert not decodes(method.input_type, data)
            code, details = fuzz_fleet.call(method, data)
            assert code == grpc.StatusCode.INVALID_ARGUMENT, f"{code.name}: {details}"
    finally:
        fuzz_fleet.check(offsets)
