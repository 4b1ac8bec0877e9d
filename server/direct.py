"""Direct writes: the channel writes a frame straight to a subscriber's transport, without awaiting.

The per-frame fan-out path. Waking one writer task per subscriber per frame (a future, a task
step, starlette's and uvicorn's ``send`` layers) costs far more than the write itself; a bare
``websockets.broadcast`` writes every connection's transport in one loop. This module does the
same under uvicorn: :class:`CaptureSend` (an ASGI middleware, outermost) keeps uvicorn's own
``send`` of each websocket in its scope; that ``send`` is a bound method of the connection's
uvicorn protocol object, which holds the asyncio ``transport``, its flow-control event
(``writable``, cleared by ``pause_writing`` when the transport's buffer is over its high-water
mark) and ``close_sent``. Both uvicorn implementations with that shape are supported:
``websockets-sansio`` (``WebSocketsSansIOProtocol``) and ``wsproto`` (``WSProtocol``); with
another (the legacy ``websockets`` implementation) :func:`writer_for` returns None and the
subscriber keeps its writer task for every message.

A server's websocket frames are not masked (RFC 6455 sec. 5.1), so the bytes on the wire are
the same for every subscriber: the channel frames each message once (:func:`server.wire.ws_frame`)
and writes that one object to every transport. uvicorn's protocol object is not told about
these writes; that is sound because the server never fragments a message (so no frame of its
own is ever split by ours) and :meth:`DirectWriter.write` refuses once a close was sent or the
transport is closing: from then on uvicorn writes alone.
"""

from __future__ import annotations

import asyncio
from typing import Any

#: the scope key under which :class:`CaptureSend` keeps the server's own ASGI ``send``
SCOPE_KEY = "emoface.asgi_send"

_SUPPORTED = {
    "uvicorn.protocols.websockets.websockets_sansio_impl": "websockets-sansio",
    "uvicorn.protocols.websockets.wsproto_impl": "wsproto",
}


class CaptureSend:
    """ASGI middleware: for a websocket scope, keep the server's ``send`` in ``scope[SCOPE_KEY]``."""

    def __init__(self, app) -> None:
        self.app = app

    async def __call__(self, scope, receive, send):
        if scope["type"] == "websocket":
            scope[SCOPE_KEY] = send
        await self.app(scope, receive, send)


class DirectWriter:
    """Write whole websocket frames to one connection's transport; ``write`` never blocks or awaits."""

    __slots__ = ("proto", "transport", "writable", "implementation")

    def __init__(self, proto: Any, implementation: str) -> None:
        self.proto = proto
        self.transport: asyncio.Transport = proto.transport
        self.writable: asyncio.Event = proto.writable
        self.implementation = implementation

    def write(self, framed: bytes) -> bool:
        """Write ``framed`` (a whole frame) now; False (nothing written) when the transport is paused
        (its buffer is over the high-water mark: the peer does not keep up) or the connection closes."""
        if self.proto.close_sent or not self.writable.is_set() or self.transport.is_closing():
            return False
        self.transport.write(framed)
        return True

    def buffered(self) -> int:
        """Bytes written but not yet taken by the kernel."""
        return self.transport.get_write_buffer_size()


def writer_for(send: Any) -> DirectWriter | None:
    """A :class:`DirectWriter` for the connection whose uvicorn ASGI ``send`` this is, or None."""
    proto = getattr(send, "__self__", None)
    if proto is None:
        return None
    implementation = _SUPPORTED.get(type(proto).__module__)
    if implementation is None:
        return None
    transport = getattr(proto, "transport", None)
    if transport is None or not isinstance(getattr(proto, "writable", None), asyncio.Event) or not hasattr(proto, "close_sent"):
        return None  # a uvicorn release whose protocol object has another shape: use the writer task
    return DirectWriter(proto, implementation)
