"""A client of the Foxglove WebSocket protocol (subprotocol ``foxglove.websocket.v1``), written to the
protocol's specification (foxglove/ws-protocol, docs/spec.md) with the ``websockets`` package: the
test's and the loop benchmark's stand-in for a viewer.

It offers the subprotocols as Lichtblick 1.28 does, ``foxglove.websocket.v1`` and
``foxglove.sdk.v1``: foxglove-sdk 0.30's server accepts only the second name, under which it
speaks the same messages.

Server → client: JSON text frames ``serverInfo``, ``advertise`` {channels: [{id, topic, encoding,
schemaName, schema, schemaEncoding}]}, ``unadvertise``; binary frames opcode 0x01 "message data":
uint32 subscription id, uint64 log time (ns), payload (all little-endian).
Client → server: ``subscribe`` {subscriptions: [{id, channelId}]}.
"""
from __future__ import annotations

import json
import struct
import threading
import time
from dataclasses import dataclass, field

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection, connect

SUBPROTOCOLS = ("foxglove.websocket.v1", "foxglove.sdk.v1")
MESSAGE_DATA = 0x01
_HEADER = struct.Struct("<BIQ")


@dataclass
class Channel:
    id: int
    topic: str
    encoding: str
    schema_name: str
    schema: dict
    schema_encoding: str


@dataclass
class Received:
    """What arrived per topic: (log time ns, receive time s on time.monotonic, payload bytes)."""
    messages: dict[str, list[tuple[int, float, bytes]]] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    server_info: dict | None = None


def open_connection(uri: str, timeout_s: float = 30.0) -> ClientConnection:
    """Connect, retrying while the server is not yet listening (it starts with the run)."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return connect(uri, subprotocols=list(SUBPROTOCOLS), open_timeout=5, max_size=None, legacy=True)
        except (OSError, TimeoutError):
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)


class LiveClient:
    """Subscribes to every channel the server advertises, on a thread of its own, and keeps what
    arrives (``received``) until close() or the server goes away."""

    def __init__(self, uri: str, stall_after_s: float | None = None,
                 connect_timeout_s: float = 30.0) -> None:
        """stall_after_s: subscribe to what is advertised until then, then stop reading (a stalled
        viewer whose socket stays open)."""
        self.connection = open_connection(uri, connect_timeout_s)
        assert self.connection.subprotocol in SUBPROTOCOLS, self.connection.subprotocol
        self.received = Received()
        self._stall_at = None if stall_after_s is None else time.monotonic() + stall_after_s
        self._next_subscription = 1
        self._topic_by_subscription: dict[int, str] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="live-client", daemon=True)
        self._thread.start()

    def _subscribe(self, channels: list[dict]) -> None:
        subscriptions = []
        for channel in channels:
            entry = Channel(channel["id"], channel["topic"], channel["encoding"],
                            channel["schemaName"], json.loads(channel["schema"]),
                            channel.get("schemaEncoding", ""))
            self.received.channels[entry.id] = entry
            self.received.messages.setdefault(entry.topic, [])
            subscriptions.append({"id": self._next_subscription, "channelId": entry.id})
            self._topic_by_subscription[self._next_subscription] = entry.topic
            self._next_subscription += 1
        if subscriptions:
            self.connection.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                if self._stall_at is not None and time.monotonic() > self._stall_at:
                    return  # stalled from here on: the socket stays open, unread
                try:
                    frame = self.connection.recv(timeout=0.2)
                except TimeoutError:
                    continue
                if isinstance(frame, str):
                    message = json.loads(frame)
                    if message["op"] == "serverInfo":
                        self.received.server_info = message
                    elif message["op"] == "advertise":
                        self._subscribe(message["channels"])
                elif frame and frame[0] == MESSAGE_DATA:
                    _op, subscription, log_time_ns = _HEADER.unpack_from(frame)
                    topic = self._topic_by_subscription.get(subscription)
                    if topic is not None:
                        self.received.messages[topic].append(
                            (log_time_ns, time.monotonic(), bytes(frame[_HEADER.size:])))
        except ConnectionClosed:
            return

    def close(self) -> Received:
        self._stop.set()
        self._thread.join(5.0)
        self.connection.close()
        return self.received
