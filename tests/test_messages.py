"""Control messages (protocol.messages): msgpack maps with a type, versioned, strictly checked."""

import msgpack
import pytest

from protocol.errors import ProtocolError
from protocol.messages import (
    MESSAGE_TYPES,
    Beliefs,
    End,
    Error,
    Hello,
    Play,
    Resync,
    Stats,
    Subscribe,
    Unsubscribe,
    decode_message,
    encode_message,
    is_control,
)

EXAMPLES = [
    Hello(fps=25.0, fap_quant=2, faps=(3, 19, 20), intra_interval=50, frames_per_message=5, channel="lobby"),
    Subscribe(channel="lobby", versions=(2,)),
    Unsubscribe(channel="lobby"),
    Play(word="worried", intensity=0.8, onset=0.4, apex=1.0, offset=0.6, profile=2),
    Error(code="unknown-word", message="no word 'worriedd'; did you mean 'worried'?"),
    Stats(values={"frames": 10, "kbit_per_s": 0.4, "channel": "lobby"}),
    End(reason="done", frames=120),
    Beliefs(emotions={"fear": 0.7, "joy": 0.0}, frame=12, profiles={"fear P(8)": 0.6}, best="fear"),
    Resync(channel="lobby"),
]


@pytest.mark.parametrize("msg", EXAMPLES, ids=lambda m: m.TYPE)
def test_round_trip_every_type(msg):
    data = encode_message(msg)
    assert is_control(data) and decode_message(data) == msg
    assert msgpack.unpackb(data)["type"] == msg.TYPE


def test_every_type_has_an_example():
    assert {m.TYPE for m in EXAMPLES} == set(MESSAGE_TYPES)


def test_subscribe_version_negotiation():
    assert Subscribe(channel="x", versions=(0, 1, 2, 7)).chosen_version() == 2
    with pytest.raises(ProtocolError, match="no common protocol version"):
        Subscribe(channel="x", versions=(1,)).chosen_version()  # version 1 (2-byte headers) is no longer written


def test_unknown_extra_fields_are_ignored():
    d = Play(word="sad").to_dict() | {"future_field": [1, 2]}
    assert decode_message(msgpack.packb(d)) == Play(word="sad")


@pytest.mark.parametrize(
    "obj,match",
    [
        ([1, 2], "not a control message"),
        ({"x": 1}, "no 'type'"),
        ({"type": 3}, "'type' must be a string"),
        ({"type": "dance"}, "unknown control message type 'dance'"),
        ({"type": "hello", "version": 1, "fps": 25, "fap_quant": 1, "faps": [3], "intra_interval": 5}, "version 1; this decoder reads version"),
        ({"type": "hello", "version": 3, "fps": 25, "fap_quant": 1, "faps": [3], "intra_interval": 5}, "version 3"),
        ({"type": "hello", "version": 2, "fps": 25, "fap_quant": 1, "faps": [3]}, "intra_interval"),
        ({"type": "hello", "version": 2, "fps": 25, "fap_quant": 99, "faps": [3], "intra_interval": 5}, "fap_quant"),
        ({"type": "hello", "version": 2, "fps": 25, "fap_quant": 1, "faps": [2], "intra_interval": 5}, "faps"),
        ({"type": "hello", "version": 2, "fps": "fast", "fap_quant": 1, "faps": [3], "intra_interval": 5}, "fps must be a number"),
        ({"type": "play"}, "needs a 'word'"),
        ({"type": "play", "word": ""}, "empty"),
        ({"type": "play", "word": "sad", "intensity": -1}, "out of range"),
        ({"type": "play", "word": "sad", "onset": float("nan")}, "finite"),
        ({"type": "error", "code": "x"}, "needs a 'message'"),
        ({"type": "stats", "values": {"a": [1]}}, "finite number or a string"),
        ({"type": "beliefs", "emotions": {"fear": "high"}}, "must be a number"),
        ({"type": "subscribe", "channel": "x", "versions": []}, "non-empty"),
        ({"type": "end", "frames": -1}, "out of range"),
    ],
)
def test_bad_messages_are_rejected_with_a_reason(obj, match):
    with pytest.raises(ProtocolError, match=match):
        decode_message(msgpack.packb(obj))


@pytest.mark.parametrize("data,match", [(b"", "not a control"), (b"\x81", "not valid msgpack"), (b"\x80\x00", "bytes after"),
                                        (b"\x81\xa1t\xc1", "not valid msgpack"), (b"\x00\x01", "not a control")])
def test_bad_bytes(data, match):
    with pytest.raises(ProtocolError, match=match):
        decode_message(data)
