"""The few facts of the wire format (protocol/SPEC.md) the server needs without decoding.

Every websocket message is binary; its first byte tells the kind: a msgpack map marker
(0x80-0x8f, 0xde, 0xdf) is a control message, 0x00-0x7f a frame message whose header bit 14
says whether it starts with an intra frame. The channel never decodes what it forwards.
"""

from __future__ import annotations

import functools
from typing import Any


def is_frame(message: bytes) -> bool:
    return len(message) >= 2 and message[0] < 0x80


def is_intra(message: bytes) -> bool:
    """A frame message starting with an intra frame (bit 14 of the 2-byte header)."""
    return len(message) >= 2 and message[0] < 0x80 and bool(message[0] & 0x40)


def is_control(message: bytes) -> bool:
    return len(message) >= 1 and (0x80 <= message[0] <= 0x8F or message[0] in (0xDE, 0xDF))


def seq(message: bytes) -> int:
    """The 14-bit sequence number of a frame message."""
    return ((message[0] & 0x3F) << 8) | message[1]


@functools.cache
def _classes() -> dict[str, type]:
    from protocol import messages

    return {cls.TYPE: cls for cls in vars(messages).values() if isinstance(cls, type) and isinstance(getattr(cls, "TYPE", None), str)}


def control(kind: str, **fields: Any) -> bytes:
    """Encode a control message of protocol.messages by its TYPE ("end", "stats", "error", "beliefs", ...)."""
    from protocol.messages import encode_message

    return encode_message(_classes()[kind](**fields))
