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
import re
import struct
import threading
import time
from dataclasses import dataclass, field

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection, connect

SUBPROTOCOLS = ("foxglove.websocket.v1", "foxglove.sdk.v1")
MESSAGE_DATA = 0x01
UNKNOWN_CHANNEL = re.compile(r"Unknown channel ID: (\d+)")
MAX_RESUBSCRIPTIONS = 10
"""Times one channel is subscribed to again after refusals before the client gives up on it."""
RESUBSCRIBE_DELAY_S = 0.05
"""Wait before the first renewed subscription, doubled at each refusal of the same channel (up to
1 s): a renewal sent at once can fall into the same moment again on a loaded machine."""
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
    statuses: list[dict] = field(default_factory=list)
    """The server's status messages ({level, message}), e.g. a refused subscription."""
    resubscribed: list[str] = field(default_factory=list)
    """Topics subscribed to again after the server refused the first subscription."""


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
        self._resubscriptions: dict[int, int] = {}
        self._due: list[tuple[float, Channel]] = []   # (monotonic s, channel): renewals to send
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
            subscriptions.append(self._subscription(entry))
        if subscriptions:
            self.connection.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))

    def _subscription(self, channel: Channel) -> dict:
        subscription = {"id": self._next_subscription, "channelId": channel.id}
        self._topic_by_subscription[self._next_subscription] = channel.topic
        self._next_subscription += 1
        return subscription

    def _subscribe_to(self, channel: Channel) -> None:
        self.connection.send(json.dumps({"op": "subscribe",
                                         "subscriptions": [self._subscription(channel)]}))

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                if self._stall_at is not None and time.monotonic() > self._stall_at:
                    return  # stalled from here on: the socket stays open, unread
                self._renew_due_subscriptions()
                try:
                    frame = self.connection.recv(timeout=0.05 if self._due else 0.2)
                except TimeoutError:
                    continue
                if isinstance(frame, str):
                    message = json.loads(frame)
                    if message["op"] == "serverInfo":
                        self.received.server_info = message
                    elif message["op"] == "advertise":
                        self._subscribe(message["channels"])
                    elif message["op"] == "status":
                        self._on_status(message)
                elif frame and frame[0] == MESSAGE_DATA:
                    _op, subscription, log_time_ns = _HEADER.unpack_from(frame)
                    topic = self._topic_by_subscription.get(subscription)
                    if topic is not None:
                        self.received.messages[topic].append(
                            (log_time_ns, time.monotonic(), bytes(frame[_HEADER.size:])))
        except ConnectionClosed:
            return

    def _on_status(self, message: dict) -> None:
        """Keep the server's status; subscribe again, a moment later, to a channel it refused as
        unknown although it had advertised it. foxglove-sdk 0.30 sends a new channel's
        advertisement before it adds the channel to the client's table, so a subscription that
        comes back quickly enough is refused ("Unknown channel ID: N") and, without this, that
        topic stays empty for good."""
        self.received.statuses.append(message)
        refused = UNKNOWN_CHANNEL.search(str(message.get("message", "")))
        if refused is None:
            return
        channel = self.received.channels.get(int(refused.group(1)))
        if channel is None or self._resubscriptions.get(channel.id, 0) >= MAX_RESUBSCRIPTIONS:
            return
        refusals = self._resubscriptions.get(channel.id, 0)
        self._resubscriptions[channel.id] = refusals + 1
        self.received.resubscribed.append(channel.topic)
        delay_s = min(RESUBSCRIBE_DELAY_S * 2 ** refusals, 1.0)
        self._due.append((time.monotonic() + delay_s, channel))

    def _renew_due_subscriptions(self) -> None:
        now = time.monotonic()
        due = [channel for at, channel in self._due if at <= now]
        self._due = [(at, channel) for at, channel in self._due if at > now]
        for channel in due:
            self._subscribe_to(channel)

    def wait_for_messages(self, topics: set[str], timeout_s: float) -> None:
        """Until a message has arrived on each of these topics: the server's acknowledgement of
        the subscriptions (the protocol has no other). Fails naming the topics still empty and
        what the server said."""
        deadline = time.monotonic() + timeout_s
        while True:
            empty = sorted(t for t in topics if not self.received.messages.get(t))
            if not empty:
                return
            if time.monotonic() > deadline or not self._thread.is_alive():
                raise AssertionError(f"no message within {timeout_s} s on {empty}; advertised "
                                     f"{sorted(c.topic for c in self.received.channels.values())}; "
                                     f"server status messages: {self.received.statuses}")
            time.sleep(0.05)

    def close(self) -> Received:
        self._stop.set()
        self._thread.join(5.0)
        self.connection.close()
        return self.received
