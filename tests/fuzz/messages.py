"""Hypothesis strategies made from protobuf descriptors: what the fuzz tier sends.

Everything is derived from a message's descriptor, so a field or a method added to a .proto is
fuzzed without an edit here. ``payloads`` mixes, in the wire bytes a client can send:

- random messages: every field drawn from values at and past the edges (numbers at their
  type's limits, NaN and infinities, names and texts around ``ling.limits`` and far beyond,
  odd unicode, key-expression characters, unknown enum values, long repeated fields);
- mutations of a valid message (a seed): one, or any number, of its fields replaced by such
  values;
- wire-level damage to either: truncated, a byte flipped, an unknown field or a known field
  number with the wrong wire type appended, random bytes.

``decodes`` tells which payloads the receiver can parse at all.
"""

from __future__ import annotations

from collections.abc import Mapping

from google.protobuf import message_factory
from google.protobuf.descriptor import Descriptor, EnumDescriptor, FieldDescriptor
from google.protobuf.message import DecodeError, Message
from hypothesis import strategies as st

from ling.limits import ID_FORBIDDEN, MAX_NAME, MAX_TEXT

#: How deep a random message nests messages (a Timestamp inside an entry inside a change).
DEPTH = 3
#: Texts that have tripped parsers, loggers and key expressions elsewhere.
ODD_TEXTS = (
    "",
    " ",
    "\x00",
    "\n\r\t",
    "\u202e\u200b\ufeff",
    "🤖" * 50,
    "Ω≈ç√∫˜µ≤≥÷",
    "../../etc/passwd",
    "ling/v1/**",
    "%s%n%x{0}",
    "' OR 1=1; --",
    "F (",
    "G F (window & F fridge)",
    *ID_FORBIDDEN,
)
#: Lengths just inside and outside the limits on names and texts, and far past them.
EDGE_LENGTHS = (MAX_NAME, MAX_NAME + 1, MAX_TEXT, MAX_TEXT + 1, 65_536)

_INTS = {
    FieldDescriptor.TYPE_INT32: (-(2**31), 2**31 - 1),
    FieldDescriptor.TYPE_SINT32: (-(2**31), 2**31 - 1),
    FieldDescriptor.TYPE_SFIXED32: (-(2**31), 2**31 - 1),
    FieldDescriptor.TYPE_INT64: (-(2**63), 2**63 - 1),
    FieldDescriptor.TYPE_SINT64: (-(2**63), 2**63 - 1),
    FieldDescriptor.TYPE_SFIXED64: (-(2**63), 2**63 - 1),
    FieldDescriptor.TYPE_UINT32: (0, 2**32 - 1),
    FieldDescriptor.TYPE_FIXED32: (0, 2**32 - 1),
    FieldDescriptor.TYPE_UINT64: (0, 2**64 - 1),
    FieldDescriptor.TYPE_FIXED64: (0, 2**64 - 1),
}


def integers(low: int, high: int) -> st.SearchStrategy[int]:
    """Integers of a range, its ends and the small numbers near 0 often."""
    edges = sorted({low, high, 0, 1, -1 if low < 0 else 2, high - 1, low + 1})
    return (
        st.sampled_from(edges)
        | st.integers(-3, 100).filter(lambda n: low <= n)
        | st.integers(low, high)
    )


def texts() -> st.SearchStrategy[str]:
    """Strings of every kind: short random unicode, odd ones, lengths at and past the limits."""
    return st.one_of(
        st.text(max_size=30),
        st.sampled_from(ODD_TEXTS),
        st.builds(_tiled, st.text(min_size=1, max_size=5), st.sampled_from(EDGE_LENGTHS)),
    )


def _tiled(text: str, length: int) -> str:
    """``text`` repeated to ``length`` characters: long strings, drawn fast."""
    return (text * (length // len(text) + 1))[:length]


def _scalars(field: FieldDescriptor) -> st.SearchStrategy[object]:
    kind = field.type
    if kind in _INTS:
        return integers(*_INTS[kind])
    if kind == FieldDescriptor.TYPE_DOUBLE:
        return st.floats() | st.sampled_from((1e308, -1e308, 5e-324, 10.0, 10.000001, -10.0))
    if kind == FieldDescriptor.TYPE_FLOAT:
        return st.floats(width=32)
    if kind == FieldDescriptor.TYPE_BOOL:
        return st.booleans()
    if kind == FieldDescriptor.TYPE_STRING:
        return texts()
    if kind == FieldDescriptor.TYPE_BYTES:
        return st.binary(max_size=64)
    if kind == FieldDescriptor.TYPE_ENUM and field.enum_type is not None:
        return enums(field.enum_type)
    raise TypeError(f"no strategy for field {field.full_name} of type {kind}")


def enums(enum: EnumDescriptor) -> st.SearchStrategy[int]:
    """An enum's values, and numbers it does not define (proto3 enums are open)."""
    return st.sampled_from([v.number for v in enum.values]) | integers(-(2**31), 2**31 - 1)


def _values(field: FieldDescriptor, depth: int) -> st.SearchStrategy[object]:
    if field.message_type is not None:
        return messages(field.message_type, depth + 1)
    return _scalars(field)


def _field(field: FieldDescriptor, depth: int) -> st.SearchStrategy[object]:
    one = _values(field, depth)
    if not field.is_repeated:
        return one
    if field.type == FieldDescriptor.TYPE_MESSAGE:
        return st.lists(one, max_size=3)
    # one short value many times, past every count limit (drawn fast, a message of kilobytes)
    short = st.text(max_size=3) if field.type == FieldDescriptor.TYPE_STRING else one
    many = st.builds(lambda value, n: [value] * n, short, st.integers(90, 300))
    return st.lists(one, max_size=5) | many


def _assign(message: Message, field: FieldDescriptor, value: object) -> None:
    if field.is_repeated:
        target = getattr(message, field.name)
        del target[:]
        if field.type == FieldDescriptor.TYPE_MESSAGE:
            for item in value:  # type: ignore[attr-defined]
                target.add().CopyFrom(item)
        else:
            target.extend(value)
    elif field.type == FieldDescriptor.TYPE_MESSAGE:
        getattr(message, field.name).CopyFrom(value)
    else:
        setattr(message, field.name, value)


def messages(
    descriptor: Descriptor, depth: int = 0, base: Message | None = None
) -> st.SearchStrategy[Message]:
    """Messages of ``descriptor``: any subset of its fields set to drawn values, on top of
    ``base`` (a valid message, which this mutates) or of an empty message."""
    cls = message_factory.GetMessageClass(descriptor)
    if depth > DEPTH:
        return st.just(cls())
    fields = {f.name: _field(f, depth) for f in descriptor.fields}

    def build(drawn: Mapping[str, object]) -> Message:
        message = cls()
        if base is not None:
            message.CopyFrom(base)
        for name, value in drawn.items():
            _assign(message, descriptor.fields_by_name[name], value)
        return message

    chosen = st.fixed_dictionaries({}, optional=fields)
    return chosen.map(build)


def mutants(descriptor: Descriptor, base: Message) -> st.SearchStrategy[Message]:
    """``base`` (a valid message) with one field replaced by a drawn value: past the checks of
    the others, to the one that must refuse it."""
    cls = message_factory.GetMessageClass(descriptor)

    def replaced(field: FieldDescriptor, value: object) -> Message:
        message = cls()
        message.CopyFrom(base)
        _assign(message, field, value)
        return message

    if not descriptor.fields:
        return st.just(base)
    return st.sampled_from(list(descriptor.fields)).flatmap(
        lambda field: _field(field, 0).map(lambda value: replaced(field, value))
    )


def _varint(n: int) -> bytes:
    out = bytearray()
    while True:
        byte, n = n & 0x7F, n >> 7
        out.append(byte | (0x80 if n else 0))
        if not n:
            return bytes(out)


@st.composite
def damaged(draw: st.DrawFn, payloads: st.SearchStrategy[bytes], descriptor: Descriptor) -> bytes:
    """A payload damaged on the wire."""
    data = draw(payloads)
    how = draw(st.sampled_from(("truncate", "flip", "unknown", "wire type", "random")))
    if how == "truncate" and data:
        return data[: draw(st.integers(0, len(data) - 1))]
    if how == "flip" and data:
        at = draw(st.integers(0, len(data) - 1))
        return data[:at] + bytes([data[at] ^ draw(st.integers(1, 255))]) + data[at + 1 :]
    if how in ("unknown", "wire type"):
        known = [f.number for f in descriptor.fields]
        if how == "unknown" or not known:
            number = draw(st.integers(max(known, default=0) + 1, 2**29 - 1))
        else:
            number = draw(st.sampled_from(known))
        wire = draw(st.sampled_from((0, 1, 2, 5)))
        body = {0: _varint(draw(st.integers(0, 2**64 - 1))), 1: bytes(8), 5: bytes(4)}.get(
            wire, _varint(3) + b"abc"
        )
        return data + _varint(number << 3 | wire) + body
    return draw(st.binary(max_size=256))


def payloads(descriptor: Descriptor, seeds: list[Message]) -> st.SearchStrategy[bytes]:
    """Wire bytes for a receiver of ``descriptor``: mutations of ``seeds`` (of the empty
    message when there are none), one field most often, and random messages; a quarter of
    them damaged."""
    valid = st.sampled_from([*seeds] or [message_factory.GetMessageClass(descriptor)()])
    one = valid.flatmap(lambda seed: mutants(descriptor, seed))
    many = valid.flatmap(lambda seed: messages(descriptor, base=seed))
    whole = st.one_of(one, one, many, messages(descriptor)).map(lambda m: m.SerializeToString())
    return st.one_of(whole, whole, whole, damaged(whole, descriptor))


def decodes(descriptor: Descriptor, data: bytes) -> bool:
    """Whether a receiver of ``descriptor`` can parse ``data``."""
    try:
        message_factory.GetMessageClass(descriptor).FromString(data)
    except DecodeError:
        return False
    return True
