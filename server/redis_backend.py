"""Scale-out: channels shared by every process on the same Redis (``EMOFACE_REDIS_URL``).

Why pub/sub and not streams: a live FAP channel is a clock, not a log. A subscriber wants the
current face, never the history; a late or lost frame is worth nothing once the next intra
frame is out, and the decoder already recovers from gaps (seq numbers, intra frames, the join
state). Pub/sub gives exactly that: Redis fans each message out once per *process* (each process
then fans out to its own subscribers), keeps nothing (no trimming, memory bounded by the
output-buffer limits), and adds no polling. Streams would add persistence, ids and replay that
a live channel cannot use, plus XADD trimming and a blocking XREAD per process per channel.
What must survive a process, the driver's lease and the last ``play`` command, lives in plain
keys with expiries.

Keys and channels (``{c}`` = channel name):
- ``emoface:lease:{c}``: the instance driving ``c`` (``SET NX PX ttl``; renewed every ttl/3 by
  a compare-and-extend script; released on shutdown). A process that dies stops renewing: the
  lease expires and a process with subscribers on ``c`` takes it within one ttl.
- ``emoface:epoch:{c}``: the channel's frame clock origin (frame n at epoch + n/fps), set once,
  so a new driver continues the same frame numbering.
- ``emoface:hello:{c}``: the driver's hello (stream parameters), for processes that join later.
- ``emoface:play:{c}``: the last play command (msgpack, with its start time), so a new driver
  resumes the animation where it should be now.
- pub/sub ``emoface:frames:{c}``: every message the driver sends (envelope: flags, instance,
  the message bytes unchanged); ``emoface:cmd:{c}``: driving commands from the other processes
  (play, relayed FAP frames, beliefs) to the driver.
"""

from __future__ import annotations

import asyncio
import logging
import time
from typing import Any

import msgpack

log = logging.getLogger("emoface.redis")

_RENEW = """
if redis.call('GET', KEYS[1]) == ARGV[1] then
  return redis.call('PEXPIRE', KEYS[1], ARGV[2])
end
return 0
"""
_RELEASE = """
if redis.call('GET', KEYS[1]) == ARGV[1] then
  return redis.call('DEL', KEYS[1])
end
return 0
"""

HELLO = 1


def envelope(instance: bytes, message: bytes, hello: bool) -> bytes:
    return bytes((HELLO if hello else 0, len(instance))) + instance + message


def open_envelope(data: bytes) -> tuple[bytes, bytes, bool]:
    n = data[1]
    return data[2 : 2 + n], data[2 + n :], bool(data[0] & HELLO)


class RedisBackend:
    """Channels in Redis: leases, shared clock, pub/sub frames (see the module docstring)."""

    name = "redis"

    def __init__(self, hub, url: str) -> None:
        self.hub = hub
        self.url = url
        self.ttl_ms = int(hub.settings.lease_ttl * 1000)
        self.me = hub.instance.encode()[:200]
        self.redis = None
        self.pubsub = None
        self._tasks: dict[str, asyncio.Task] = {}
        self._reader: asyncio.Task | None = None
        self._sender: asyncio.Task | None = None
        self._outbox: asyncio.Queue | None = None
        self._ok = False

    # ------------------------------------------------------------------ life
    async def start(self) -> None:
        import redis.asyncio as aioredis

        self.redis = aioredis.Redis.from_url(self.url, socket_timeout=5, socket_connect_timeout=5, health_check_interval=10)
        await self.redis.ping()
        self._renew = self.redis.register_script(_RENEW)
        self._release = self.redis.register_script(_RELEASE)
        self.pubsub = self.redis.pubsub(ignore_subscribe_messages=True)
        await self.pubsub.subscribe("emoface:_")  # a pub/sub connection must subscribe before get_message
        self._outbox = asyncio.Queue(maxsize=4096)
        loop = asyncio.get_running_loop()
        self._reader = loop.create_task(self._read(), name="redis-reader")
        self._sender = loop.create_task(self._send(), name="redis-sender")
        self._ok = True

    async def stop(self) -> None:
        for task in self._tasks.values():
            task.cancel()
        for name in list(self._tasks):
            try:
                await self._release(keys=[f"emoface:lease:{name}"], args=[self.me])
            except Exception:
                pass
        self._tasks.clear()
        if self._outbox is not None:
            deadline = time.monotonic() + 1.0
            while not self._outbox.empty() and time.monotonic() < deadline:
                await asyncio.sleep(0.01)
        for task in (self._reader, self._sender):
            if task is not None:
                task.cancel()
        try:
            if self.pubsub is not None:
                await self.pubsub.aclose()
            if self.redis is not None:
                await self.redis.aclose()
        except Exception:
            pass
        self._ok = False

    def healthy(self) -> bool:
        return self._ok

    # ------------------------------------------------------------------ channels
    def channel_added(self, channel) -> None:
        loop = asyncio.get_running_loop()
        self._tasks[channel.name] = loop.create_task(self._lease(channel), name=f"lease:{channel.name}")

    def channel_removed(self, channel) -> None:
        task = self._tasks.pop(channel.name, None)
        if task is not None:
            task.cancel()
        asyncio.get_running_loop().create_task(self._forget(channel.name, channel.driving))

    async def _forget(self, name: str, was_driving: bool) -> None:
        try:
            await self.pubsub.unsubscribe(f"emoface:frames:{name}", f"emoface:cmd:{name}")
            await self._release(keys=[f"emoface:lease:{name}"], args=[self.me])
        except Exception:
            pass

    def subscribed(self, channel) -> None:
        pass

    def unsubscribed(self, channel) -> None:
        pass

    async def _lease(self, ch) -> None:
        """Join the channel, then contend for (or keep) its lease every ttl/3."""
        r = self.redis
        name = ch.name
        try:
            await r.set(f"emoface:epoch:{name}", repr(ch.epoch), nx=True)
            ch.epoch = float(await r.get(f"emoface:epoch:{name}"))
            await self.pubsub.subscribe(f"emoface:frames:{name}", f"emoface:cmd:{name}")
            hello = await r.get(f"emoface:hello:{name}")
            if hello and ch.join_state() == []:  # the stream parameters, for subscribers here before the next hello
                ch.deliver(hello, hello=True)
        except Exception as exc:
            log.warning("channel %s: cannot join Redis: %s", name, exc)
        period = self.ttl_ms / 3000
        key = f"emoface:lease:{name}"
        while True:
            try:
                if ch.driving:
                    if not await self._renew(keys=[key], args=[self.me, self.ttl_ms]):
                        log.warning("channel %s: lost the lease", name)
                        ch.stop_driving()
                elif await r.set(key, self.me, nx=True, px=self.ttl_ms):
                    raw = await r.get(f"emoface:play:{name}")
                    resume = msgpack.unpackb(raw, raw=False) if raw else None
                    ch.start_driving(resume=resume)
                else:
                    holder = await r.get(key)
                    if holder == self.me:  # ours, but not driving (the frame loop stopped): drive again
                        ch.start_driving(resume=None)
                    ch.driver = holder.decode(errors="replace") if holder else None
                self._ok = True
            except asyncio.CancelledError:
                raise
            except Exception as exc:  # Redis away: stop driving (another process may take over), retry
                self._ok = False
                log.warning("channel %s: Redis error: %s", name, exc)
                if ch.driving:
                    ch.stop_driving()
            await asyncio.sleep(period)

    # ------------------------------------------------------------------ traffic
    def published(self, channel, message: bytes, hello: bool) -> None:
        if not channel.driving or self._outbox is None:
            return
        if hello:
            asyncio.get_running_loop().create_task(self.redis.set(f"emoface:hello:{channel.name}", message))
        try:
            self._outbox.put_nowait((f"emoface:frames:{channel.name}", envelope(self.me, message, hello)))
        except asyncio.QueueFull:  # Redis too slow: drop (remote decoders resync at the next intra)
            self.hub.counters.frames_dropped += 1

    async def command(self, channel, command: dict[str, Any]) -> None:
        if command.get("kind") == "play":
            play = command["play"]
            total = play["onset"] + play["apex"] + play["offset"]
            data = msgpack.packb(play, use_bin_type=True)
            if play.get("hold"):
                await self.redis.set(f"emoface:play:{channel.name}", data)
            else:
                await self.redis.set(f"emoface:play:{channel.name}", data, px=int(total * 1000) + 1000)
        if channel.driving:
            self.hub.apply_command(channel, command)
        else:
            await self.redis.publish(f"emoface:cmd:{channel.name}", msgpack.packb(command, use_bin_type=True))

    async def _send(self) -> None:
        while True:
            topic, data = await self._outbox.get()
            try:
                pipe = self.redis.pipeline(transaction=False)
                pipe.publish(topic, data)
                while not self._outbox.empty():
                    t, d = self._outbox.get_nowait()
                    pipe.publish(t, d)
                await pipe.execute()
                self._ok = True
            except asyncio.CancelledError:
                raise
            except Exception as exc:
                self._ok = False
                log.warning("Redis publish failed: %s", exc)
                await asyncio.sleep(0.2)

    async def _read(self) -> None:
        while True:
            try:
                message = await self.pubsub.get_message(timeout=1.0)
            except asyncio.CancelledError:
                raise
            except Exception as exc:
                self._ok = False
                log.warning("Redis pub/sub read failed: %s", exc)
                await asyncio.sleep(0.5)
                continue
            if message is None or message.get("type") != "message":
                continue
            topic = message["channel"].decode()
            _, kind, name = topic.split(":", 2)
            ch = self.hub.channels.get(name)
            if ch is None:
                continue
            data = message["data"]
            try:
                if kind == "frames":
                    sender, payload, hello = open_envelope(data)
                    if sender != self.me:
                        # (two drivers only while a stalled one has not yet seen its renewal fail)
                        ch.driver = sender.decode(errors="replace")
                        ch.deliver(payload, hello)
                elif kind == "cmd" and ch.driving:
                    self.hub.apply_command(ch, msgpack.unpackb(data, raw=False))
            except Exception:
                log.exception("channel %s: bad message on %s", name, topic)
