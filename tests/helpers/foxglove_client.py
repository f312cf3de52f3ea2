"""A Foxglove WebSocket client written from the protocol, not from the SDK:
what the Foxglove app does when it opens ``ws://HOST:8765``.

Text frames are JSON (``serverInfo``, ``advertise``, ``unadvertise``, ...);
binary ``messageData`` frames are opcode 0x01, subscription id (u32 LE), log
time (u64 LE, ns), then the payload in the channel's encoding. Protobuf
payloads are decoded with the schema the server advertised (a base64
``FileDescriptorSet``), JSON ones with ``json``.
"""

from __future__ import annotations

import asyncio
import base64
import json
import socket
import struct
import threading
import time
from collections import defaultdict
from dataclasses import dataclass, field
from typing import Any, Callable

import websockets

# The app offers both names; the SDK's server answers with the one it speaks.
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
MESSAGE_DATA = 0x01


def protobuf_decoder(name: str, descriptor_set: bytes) -> Callable[[bytes], Any]:
    """A decoder built from a FileDescriptorSet: what any protobuf reader does."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    pool = descriptor_pool.DescriptorPool()
    for file in descriptor_pb2.FileDescriptorSet.FromString(descriptor_set).file:
        pool.Add(file)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(name)).FromString


@dataclass
class Received:
    log_time_ns: int
    arrived_s: float  # time.monotonic() when the frame was read
    message: Any  # a protobuf message or a JSON value


@dataclass
class ViewerState:
    server_info: dict = field(default_factory=dict)
    channels: dict[str, dict] = field(default_factory=dict)  # topic → advertised channel
    messages: dict[str, list[Received]] = field(default_factory=lambda: defaultdict(list))


class FoxgloveClient:
    """Connects in a thread of its own, subscribes to every advertised topic
    (or those ``topics`` names) and keeps what arrives; ``read_delay_s`` makes
    it a slow viewer (a pause after each message it reads); ``decode=False``
    keeps only each payload's size (a viewer that costs its host little)."""

    def __init__(self, url: str, *, topics: set[str] | None = None, read_delay_s: float = 0.0,
                 receive_buffer_bytes: int | None = None, decode: bool = True) -> None:
        self.url, self.wanted, self.read_delay_s, self.decode = url, topics, read_delay_s, decode
        self.receive_buffer_bytes = receive_buffer_bytes
        self.state = ViewerState()
        self.subprotocol: str | None = None
        self._cond = threading.Condition()
        self._decoders: dict[int, tuple[str, Callable[[bytes], Any]]] = {}
        self._loop = asyncio.new_event_loop()
        self._closing: asyncio.Event | None = None
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="foxglove-client", daemon=True)

    def __enter__(self) -> "FoxgloveClient":
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        if self._closing is not None:
            self._loop.call_soon_threadsafe(self._closing.set)
        self._thread.join(10)

    def wait_for(self, predicate: Callable[[ViewerState], bool], timeout_s: float = 10.0) -> ViewerState:
        """Block until ``predicate(state)`` holds; raises TimeoutError with what arrived."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while not predicate(self.state):
                if self._error is not None:
                    raise self._error
                left = deadline - time.monotonic()
                if left <= 0:
                    counts = {t: len(m) for t, m in self.state.messages.items()}
                    raise TimeoutError(f"viewer: condition not met; channels {sorted(self.state.channels)}, "
                                       f"messages {counts}")
                self._cond.wait(left)
            return self.state

    # ------------------------------------------------------------------ the protocol

    def _run(self) -> None:
        try:
            self._loop.run_until_complete(self._session())
        except BaseException as exc:  # noqa: BLE001 - handed to the waiting test
            with self._cond:
                self._error = exc
                self._cond.notify_all()

    async def _session(self) -> None:
        self._closing = asyncio.Event()
        # max_queue: a viewer that stops reading stops the socket too (the library pauses it), as a hung app would.
        async with websockets.connect(self.url, subprotocols=SUBPROTOCOLS, max_size=None, max_queue=4,
                                      close_timeout=1, sock=self._socket()) as ws:
            self.subprotocol = ws.subprotocol
            reader = asyncio.ensure_future(self._read(ws))
            closing = asyncio.ensure_future(self._closing.wait())
            await asyncio.wait({reader, closing}, return_when=asyncio.FIRST_COMPLETED)
            reader.cancel()
            if reader.done() and not reader.cancelled() and reader.exception():
                raise reader.exception()

    def _socket(self) -> socket.socket:
        # A small receive buffer: what a slow link holds, so that a slow viewer's backlog is the server's.
        host, port = self.url.removeprefix("ws://").rsplit(":", 1)
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        if self.receive_buffer_bytes:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, self.receive_buffer_bytes)
        sock.connect((host, int(port.split("/")[0])))
        sock.setblocking(False)
        return sock

    async def _read(self, ws) -> None:
        next_id = 0
        async for frame in ws:
            if isinstance(frame, str):
                op = json.loads(frame)
                if op["op"] == "serverInfo":
                    with self._cond:
                        self.state.server_info = op
                        self._cond.notify_all()
                elif op["op"] == "advertise":
                    subscriptions = []
                    for channel in op["channels"]:
                        if self.wanted is not None and channel["topic"] not in self.wanted:
                            continue
                        self._decoders[next_id] = (channel["topic"], _decoder(channel))
                        subscriptions.append({"id": next_id, "channelId": channel["id"]})
                        next_id += 1
                        with self._cond:
                            self.state.channels[channel["topic"]] = channel
                            self._cond.notify_all()
                    if subscriptions:
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))
                continue
            if frame[0] != MESSAGE_DATA:
                continue
            sub_id, log_time = struct.unpack_from("<IQ", frame, 1)
            topic, decode = self._decoders[sub_id]
            payload = frame[13:]
            received = Received(log_time_ns=log_time, arrived_s=time.monotonic(),
                                message=decode(payload) if self.decode else len(payload))
            with self._cond:
                self.state.messages[topic].append(received)
                self._cond.notify_all()
            if self.read_delay_s:
                await asyncio.sleep(self.read_delay_s)  # a slow viewer, not a wait for anything


def _decoder(channel: dict) -> Callable[[bytes], Any]:
    if channel["encoding"] == "json":
        return lambda data: json.loads(data)
    if channel["encoding"] == "protobuf" and channel["schemaEncoding"] == "protobuf":
        return protobuf_decoder(channel["schemaName"], base64.b64decode(channel["schema"]))
    raise ValueError(f"channel {channel['topic']}: unexpected encoding {channel['encoding']}")
