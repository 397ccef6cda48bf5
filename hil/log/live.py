"""The live view: the log's channels served over the Foxglove WebSocket protocol (foxglove-sdk).

``LiveServer(host, port, epoch_ns)`` starts the SDK's server (``foxglove.websocket.v1``
subprotocol) in a context of its own and takes records as the log does (``write_record``): each
topic becomes a channel on first use, with the contract's schema (hil/log/contract.py) and the same
JSON body and log time the MCAP file gets, so a viewer connected live sees what it would see in the
log. Default address 127.0.0.1:8765: loopback, unless the operator names a host.

Never delaying the loop: ``channel.log`` only serializes into the SDK's per-client queues (Rust);
the SDK's own threads send from them, and when a client is slow its queue (message_backlog_size
messages) drops its oldest messages instead of growing or blocking. But the call holds the GIL, so
the gateway runs this server in a process of its own (hil/log/liveprocess.py), fed by the log
writer thread through a queue and a pipe; the loop's thread never touches it.
"""
from __future__ import annotations

import json
from collections.abc import Iterable
from typing import Any

import foxglove
import foxglove.websocket

from hil.core.records import Record
from hil.log.contract import foxglove_time, schema_for, stamped
from hil.log.json_message import encode_message

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
MESSAGE_BACKLOG = 1024
"""Messages buffered per client before the oldest are dropped (the SDK's default)."""

LATCHED_TOPICS = frozenset({"/route"})
"""Topics written rarely (at the start, on a change) whose last message a viewer needs whenever it
connects: it is sent again after a client subscribes to it (with the next record written)."""


class LiveError(Exception):
    """The live view cannot be served (e.g. the port is taken); the message says where."""


class LiveServer:
    """A Foxglove WebSocket server fed the gateway's records; close() stops it."""

    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, epoch_ns: int = 0,
                 name: str = "bluelady-hil", topics: Iterable[str] = ()) -> None:
        """topics: the channels to advertise from the start (the run's known topics); others are
        advertised when first written. foxglove-sdk 0.30 can refuse a subscription that arrives
        while the channel is being created ("Unknown channel ID"), so known ones come first."""
        self.epoch_ns = epoch_ns
        self._context = foxglove.Context()
        self._channels: dict[str, tuple[foxglove.Channel, bool]] = {}
        for topic in topics:
            self._channel(topic)
        self._resend: set[str] = set()
        self._latched: dict[str, tuple[int, bytes]] = {}
        try:
            self._server = foxglove.start_server(name=name, host=host, port=port,
                                                 context=self._context,
                                                 server_listener=_Subscriptions(self._resend),
                                                 message_backlog_size=MESSAGE_BACKLOG)
        except RuntimeError as exc:  # the SDK's FoxgloveError: bind failed, bad host
            raise LiveError(f"cannot serve the live view on {host}:{port} ({exc})") from None
        self.host, self.port = host, self._server.port
        self.messages_sent = 0

    def _channel(self, topic: str) -> tuple[foxglove.Channel, bool]:
        entry = self._channels.get(topic)
        if entry is None:
            schema = schema_for(topic)
            channel = foxglove.Channel(topic, message_encoding="json", context=self._context,
                                       schema=foxglove.Schema(name=schema.get("title", topic),
                                                              encoding="jsonschema",
                                                              data=json.dumps(schema).encode()))
            entry = self._channels[topic] = (channel, stamped(schema))
        return entry

    def write(self, topic: str, log_time_ns: int, message: dict[str, Any]) -> None:
        channel, _ = self._channel(topic)
        data = encode_message(message)
        if self._resend:  # someone subscribed to a latched topic: send its last message again
            for latched in [t for t in list(self._resend) if t in self._latched]:
                self._resend.discard(latched)
                self._channels[latched][0].log(self._latched[latched][1],
                                               log_time=self._latched[latched][0])
        if topic in LATCHED_TOPICS:
            self._latched[topic] = (log_time_ns, data)
        channel.log(data, log_time=log_time_ns)
        self.messages_sent += 1

    def write_record(self, record: Record) -> None:
        """Publish a record as the log writes it (epoch log time, foxglove timestamp filled in)."""
        log_time_ns = self.epoch_ns + round(record.t_s * 1e9)
        _, is_stamped = self._channel(record.topic)
        message = record.message
        if is_stamped:
            message = {"timestamp": foxglove_time(log_time_ns), **message}
        self.write(record.topic, log_time_ns, message)

    def write_records(self, records: Iterable[Record]) -> None:
        for record in records:
            self.write_record(record)

    def close(self) -> None:
        """Stop the server (clients are disconnected). Safe to call twice."""
        if self._server is not None:
            self._server.stop()
            self._server = None


class _Subscriptions(foxglove.websocket.ServerListener):
    """Runs on the SDK's threads: only notes which latched topics need sending again."""

    def __init__(self, resend: set[str]) -> None:
        self._resend = resend

    def on_subscribe(self, client: Any, channel: Any) -> None:
        if channel.topic in LATCHED_TOPICS:
            self._resend.add(channel.topic)  # set.add is atomic under the GIL


class Tee:
    """The log's writing interface over two writers: each record goes to both, close closes both.
    Used by the boat's log writer thread to serve the live view from the records it logs."""

    def __init__(self, log: Any, live: Any) -> None:
        self.log, self.live = log, live

    @property
    def messages_written(self) -> int:
        return self.log.messages_written

    def write_record(self, record: Record) -> None:
        self.log.write_record(record)
        self.live.write_record(record)

    def write_records(self, records: Iterable[Record]) -> None:
        for record in records:
            self.write_record(record)

    def flush(self) -> None:
        """Put what the file log holds onto the file (the idle log writer's flush,
        hil/run/realtime.py); the live view holds nothing back."""
        self.log.flush()

    def close(self) -> None:
        try:
            self.log.close()
        finally:
            self.live.close()
