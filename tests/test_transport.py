"""Endpoints, LineReader and LineWriter over real pseudo-terminals, UDP and TCP sockets on loopback.

No mocks: ptys from os.openpty, sockets bound to 127.0.0.1 port 0. Every wait is bounded (a
Condition or a poll with a deadline of a few seconds), none is a fixed sleep, so the tests hold on
a loaded 2-core machine.
"""
from __future__ import annotations

import functools
import itertools
import os
import random
import socket
import threading
import time
import tty
from collections.abc import Callable
from pathlib import Path

import pytest

from drivers.endpoint import NMEA_DEFAULT_BAUD, Endpoint, parse_endpoint
from drivers.transport import LineReader, LineWriter, backoff_delays

pytestmark = pytest.mark.realtime

DEADLINE_S = 30.0  # generous bound for anything to happen on a loaded machine


def nmea(body: str) -> bytes:
    """A sentence with its checksum (XOR of the bytes between $ and *) and CR LF."""
    checksum = functools.reduce(lambda acc, byte: acc ^ byte, body.encode(), 0)
    return f"${body}*{checksum:02X}\r\n".encode()


SENTENCES = [
    nmea("GPGGA,123519.00,5956.2580,N,01045.3370,E,2,09,0.9,2.1,M,39.6,M,1.0,0120"),
    nmea("GPRMC,123519.00,A,5956.2580,N,01045.3370,E,0.52,84.4,150624,,,D"),
    nmea("GPGST,123519.00,0.6,0.35,0.21,12.5,0.31,0.24,0.55"),
    nmea("HEHDT,84.7,T"),
    nmea("HEROT,-1.25,A"),
    nmea("GPVTG,84.4,T,,M,0.52,N,0.96,K,D"),
]


class Collector:
    """Thread-safe sink for on_line/on_event, with bounded waits on what has arrived."""

    def __init__(self) -> None:
        self._condition = threading.Condition()
        self.lines: list[tuple[float, bytes]] = []
        self.events: list[tuple[str, str, str]] = []

    def on_line(self, t_s: float, line: bytes) -> None:
        with self._condition:
            self.lines.append((t_s, line))
            self._condition.notify_all()

    def on_event(self, level: str, name: str, message: str) -> None:
        with self._condition:
            self.events.append((level, name, message))
            self._condition.notify_all()

    def wait_for(self, predicate: Callable[[], bool], what: str) -> None:
        with self._condition:
            assert self._condition.wait_for(predicate, DEADLINE_S), \
                f"timed out waiting for {what}; events: {self.events}"

    def count(self, name: str) -> int:
        return sum(1 for _, event_name, _ in self.events if event_name == name)

    def wait_lines(self, n_lines: int) -> None:
        self.wait_for(lambda: len(self.lines) >= n_lines, f"{n_lines} lines")

    def wait_event(self, name: str, n_times: int = 1) -> None:
        self.wait_for(lambda: self.count(name) >= n_times, f"{n_times} x {name}")


def poll_until(predicate: Callable[[], bool], what: str) -> None:
    deadline = time.monotonic() + DEADLINE_S
    while not predicate():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.001)


def raw_pty() -> tuple[int, int]:
    """A pty pair with the slave in raw mode (no echo, no CR/NL translation)."""
    master_fd, slave_fd = os.openpty()
    tty.setraw(slave_fd)
    return master_fd, slave_fd


def fds_open_on(path: str) -> int:
    """How many of this process's descriptors refer to path (Linux /proc)."""
    count = 0
    for fd in os.listdir("/proc/self/fd"):
        try:
            count += os.readlink(f"/proc/self/fd/{fd}") == path
        except OSError:
            pass
    return count


# -- endpoints ---------------------------------------------------------------------------------

@pytest.mark.parametrize("text, expected", [
    ("/dev/ttyUSB0?baud=38400", Endpoint("serial", "/dev/ttyUSB0?baud=38400", "/dev/ttyUSB0",
                                         baud=38400)),
    ("/dev/ttyUSB0", Endpoint("serial", "/dev/ttyUSB0", "/dev/ttyUSB0", baud=NMEA_DEFAULT_BAUD)),
    ("tmp/ttyDGPS?baud=9600", Endpoint("serial", "tmp/ttyDGPS?baud=9600", "tmp/ttyDGPS",
                                       baud=9600)),
    ("socket://10.0.0.5:4001", Endpoint("socket", "socket://10.0.0.5:4001",
                                        "socket://10.0.0.5:4001", "10.0.0.5", 4001, 4800)),
    ("rfc2217://gw.local:2217?baud=38400",
     Endpoint("rfc2217", "rfc2217://gw.local:2217?baud=38400", "rfc2217://gw.local:2217",
              "gw.local", 2217, 38400)),
    ("loop://", Endpoint("loop", "loop://", "loop://", baud=4800)),
    ("udp://127.0.0.1:10110", Endpoint("udp", "udp://127.0.0.1:10110", host="127.0.0.1",
                                       port=10110)),
    ("udp://:10110", Endpoint("udp", "udp://:10110", host="", port=10110)),
    ("udp://[::1]:10110", Endpoint("udp", "udp://[::1]:10110", host="::1", port=10110)),
    ("udpout://127.0.0.1:10110", Endpoint("udpout", "udpout://127.0.0.1:10110",
                                          host="127.0.0.1", port=10110)),
])
def test_parse_endpoint_forms(text: str, expected: Endpoint) -> None:
    endpoint = parse_endpoint(text)
    assert endpoint == expected
    assert str(endpoint) == text
    assert endpoint.is_serial == (endpoint.kind in ("serial", "socket", "rfc2217", "loop"))


@pytest.mark.parametrize("text, complaint", [
    ("", "empty"),
    ("/dev/ttyUSB0?baud=fast", "baud must be a positive whole number"),
    ("/dev/ttyUSB0?baud=0", "baud must be a positive whole number"),
    ("/dev/ttyUSB0?bauds=4800", "unknown option 'bauds'"),
    ("/dev/ttyUSB0?baud=4800&baud=9600", "more than once"),
    ("?baud=4800", "no device path"),
    ("tcp://127.0.0.1:10110", "unknown scheme 'tcp'"),
    ("socket://127.0.0.1", "missing :port"),
    ("socket://:4001", "missing host"),
    ("rfc2217://host:70000", "port must be a number"),
    ("udp://127.0.0.1:nmea", "port must be a number"),
    ("udpout://:10110", "missing host"),
    ("udpout://127.0.0.1:0", "port 0 is only allowed for udp://"),
    ("udp://:10110?baud=4800", "takes no options"),
    ("udp://127.0.0.1:10110/nmea", "unexpected path"),
    ("loop://somewhere", "takes no host"),
])
def test_parse_endpoint_rejects_with_one_line_naming_the_string(text: str, complaint: str) -> None:
    with pytest.raises(ValueError) as error:
        parse_endpoint(text)
    message = str(error.value)
    assert complaint in message
    assert repr(text.strip()) in message
    assert "\n" not in message


def test_backoff_doubles_from_initial_and_holds_at_max() -> None:
    assert list(itertools.islice(backoff_delays(0.1, 2.0), 8)) == pytest.approx(
        [0.1, 0.2, 0.4, 0.8, 1.6, 2.0, 2.0, 2.0])
    with pytest.raises(ValueError):
        backoff_delays(0.0, 1.0)
    with pytest.raises(ValueError):
        backoff_delays(3.0, 2.0)


def test_reader_and_writer_refuse_the_wrong_direction() -> None:
    collector = Collector()
    with pytest.raises(ValueError, match="udp://"):
        LineReader("udpout://127.0.0.1:10110", "dgps", collector.on_line, collector.on_event)
    with pytest.raises(ValueError, match="udpout://"):
        LineWriter("udp://127.0.0.1:10110")


# -- LineReader on a pseudo-terminal -----------------------------------------------------------

def test_pty_lines_split_across_arbitrary_chunks_stamped_on_arrival() -> None:
    master_fd, slave_fd = raw_pty()
    slave_path = os.ttyname(slave_fd)
    collector = Collector()
    # noise before the first sentence and a bare-LF sender in the middle, as real receivers do
    stream = b"\x00\xff" + b"".join(SENTENCES * 3) + SENTENCES[0].replace(b"\r\n", b"\n")
    expected = [s.rstrip(b"\r\n") for s in SENTENCES * 3 + SENTENCES[:1]]
    rng = random.Random(20240615)
    cuts = sorted(rng.sample(range(1, len(stream)), 60))
    pieces = [stream[a:b] for a, b in zip([0, *cuts], [*cuts, len(stream)])]
    reader = LineReader(f"{slave_path}?baud=38400", "dgps", collector.on_line,
                        collector.on_event).start()
    try:
        collector.wait_event("dgps.opened")
        # each piece is written only once the previous one has been read, so every cut is a
        # read boundary; t_written[k] is the time just before piece k went out
        t_written, written = [], 0
        for piece in pieces:
            t_written.append(time.monotonic())
            os.write(master_fd, piece)
            written += len(piece)
            poll_until(lambda: reader.stats.bytes >= written, f"{written} bytes read")
        collector.wait_lines(len(expected))
        t_received = time.monotonic()
        assert [line for _, line in collector.lines] == expected
        stamps = [t_s for t_s, _ in collector.lines]
        assert stamps == sorted(stamps)
        # a line is stamped when the piece holding its LF arrived: not before it was written
        end_offsets = [i + 1 for i, byte in enumerate(stream) if byte == 0x0A]
        piece_of_lf = [next(k for k, cut in enumerate([*cuts, len(stream)]) if cut >= offset)
                       for offset in end_offsets]
        for t_s, k in zip(stamps, piece_of_lf):
            assert t_written[k] <= t_s <= t_received
        stats = reader.stats
        assert stats.bytes == len(stream) and stats.lines == len(expected)
        assert stats.chunks >= len(pieces)
        assert stats.garbage == 1 and stats.garbage_bytes == 2  # the two noise bytes
        assert fds_open_on(slave_path) == 2  # ours and the reader's
    finally:
        assert reader.stop(timeout_s=DEADLINE_S)
        os.close(master_fd)
        os.close(slave_fd)
    assert not reader.is_alive()
    assert fds_open_on(slave_path) == 0  # stop() closed the reader's port
    assert collector.events[-1][1] == "dgps.closed"


def test_unplugged_device_is_reopened_after_back_off_and_lines_flow_again(tmp_path: Path) -> None:
    """A USB serial GNSS re-enumerating: the device node goes, a new one appears under the link."""
    link = tmp_path / "ttyDGPS"
    master_fd, slave_fd = raw_pty()
    link.symlink_to(os.ttyname(slave_fd))
    collector = Collector()
    reader = LineReader(str(link), "dgps", collector.on_line, collector.on_event,
                        backoff_initial_s=0.02, backoff_max_s=0.2).start()
    try:
        collector.wait_event("dgps.opened")
        os.write(master_fd, SENTENCES[0] + SENTENCES[1] + SENTENCES[2][:20])  # last one cut short
        collector.wait_lines(2)

        # unplug: the device goes away under the reader, then its node disappears
        os.close(master_fd)
        collector.wait_event("dgps.lost")
        os.close(slave_fd)
        link.unlink()
        collector.wait_event("dgps.reconnect_attempt", 2)  # retried, and retried again
        assert reader.is_alive()
        assert collector.count("dgps.reopened") == 0

        # plug in again: a new pty, the link repointed at it
        master_fd, slave_fd = raw_pty()
        link.symlink_to(os.ttyname(slave_fd))
        collector.wait_event("dgps.reopened")
        os.write(master_fd, SENTENCES[3] + SENTENCES[4])
        collector.wait_lines(4)
        assert reader.is_alive()
    finally:
        assert reader.stop(timeout_s=DEADLINE_S)
        os.close(master_fd)
        os.close(slave_fd)

    lines = [line for _, line in collector.lines]
    # the sentence cut by the unplug is dropped, not glued to the first one after the replug
    assert lines == [s.rstrip(b"\r\n") for s in SENTENCES[:2] + SENTENCES[3:5]]
    stamps = [t_s for t_s, _ in collector.lines]
    assert stamps == sorted(stamps)
    stats = reader.stats
    assert stats.losses == 1 and stats.reconnects == 1 and stats.failed_opens >= 2
    assert stats.garbage == 1 and stats.garbage_bytes == 20
    levels = {name: level for level, name, _ in collector.events}
    assert levels["dgps.lost"] == "warning" and levels["dgps.reopened"] == "info"
    order = [name for _, name, _ in collector.events if name != "dgps.reconnect_attempt"]
    assert order == ["dgps.opened", "dgps.lost", "dgps.reopened", "dgps.closed"]
    lost_message = next(m for _, name, m in collector.events if name == "dgps.lost")
    assert str(link) in lost_message and "\n" not in lost_message


def test_missing_device_is_opened_when_it_appears_and_stop_is_prompt_while_waiting(
        tmp_path: Path) -> None:
    link = tmp_path / "ttyGYRO"
    collector = Collector()
    reader = LineReader(str(link), "gyro", collector.on_line, collector.on_event,
                        backoff_initial_s=0.02, backoff_max_s=0.1).start()
    writer = None
    try:
        collector.wait_event("gyro.open_failed")
        writer = LineWriter.new_pty(link=link)  # the stand-in device's side
        assert writer.device_path == str(link)
        collector.wait_event("gyro.opened")
        assert writer.write(SENTENCES[3]) == len(SENTENCES[3])
        collector.wait_lines(1)
        assert collector.lines[0][1] == SENTENCES[3].rstrip(b"\r\n")
    finally:
        assert reader.stop(timeout_s=DEADLINE_S)
        if writer is not None:
            writer.close()
    assert not link.exists() and not link.is_symlink()  # the writer took its device away

    # stop() during a long back-off wait returns at once rather than after the wait (a back-off
    # far longer than the bound stop() is given, so that waiting it out fails)
    idle = LineReader(str(tmp_path / "absent"), "gyro", collector.on_line, collector.on_event,
                      backoff_initial_s=600.0, backoff_max_s=600.0).start()
    collector.wait_event("gyro.open_failed", 2)
    assert idle.stop(timeout_s=DEADLINE_S)


def test_reader_survives_a_failing_consumer() -> None:
    master_fd, slave_fd = raw_pty()
    delivered: list[bytes] = []
    collector = Collector()

    def fragile_on_line(t_s: float, line: bytes) -> None:
        if line.startswith(b"$GPGGA"):
            raise RuntimeError("consumer bug")
        delivered.append(line)
        collector.on_line(t_s, line)

    reader = LineReader(os.ttyname(slave_fd), "dgps", fragile_on_line, collector.on_event).start()
    try:
        collector.wait_event("dgps.opened")
        os.write(master_fd, b"".join(SENTENCES * 2))
        collector.wait_lines(2 * (len(SENTENCES) - 1))
        assert reader.is_alive()
    finally:
        assert reader.stop(timeout_s=DEADLINE_S)
        os.close(master_fd)
        os.close(slave_fd)
    assert reader.stats.callback_errors == 2
    assert collector.count("dgps.callback_failed") == 1
    assert collector.count("dgps.lost") == 0


# -- LineReader on UDP and TCP -----------------------------------------------------------------

def test_udp_datagrams_with_several_sentences_share_their_arrival_stamp() -> None:
    ticks = itertools.count()
    collector = Collector()
    reader = LineReader("udp://127.0.0.1:0", "gyro", collector.on_line, collector.on_event,
                        clock=lambda: float(next(ticks))).start()
    try:
        collector.wait_event("gyro.opened")
        host, port = reader.local_address
        datagrams = [
            SENTENCES[3] + SENTENCES[4] + SENTENCES[0],
            SENTENCES[1] + SENTENCES[2].rstrip(b"\r\n"),  # a sender that omits the last CR LF
            b"junk" + SENTENCES[5],
        ]
        with LineWriter(f"udpout://{host}:{port}") as writer:
            for n_sent, datagram in enumerate(datagrams, start=1):
                assert writer.write(datagram) == len(datagram)
                poll_until(lambda: reader.stats.chunks >= n_sent, f"datagram {n_sent}")
        collector.wait_lines(6)
    finally:
        assert reader.stop(timeout_s=DEADLINE_S)
    order = [3, 4, 0, 1, 2, 5]
    assert [line for _, line in collector.lines] == [SENTENCES[i].rstrip(b"\r\n") for i in order]
    # one clock reading per datagram, taken when it arrived: 0, 1, 2
    assert [t_s for t_s, _ in collector.lines] == [0.0, 0.0, 0.0, 1.0, 1.0, 2.0]
    stats = reader.stats
    assert stats.chunks == 3 and stats.bytes == sum(map(len, datagrams))
    assert stats.garbage == 1 and stats.garbage_bytes == 4
    # stop() closed the socket: the port can be bound again
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rebind:
        rebind.bind((host, port))


def test_tcp_eof_is_a_loss_and_the_socket_url_reconnects() -> None:
    with socket.create_server(("127.0.0.1", 0)) as server:
        server.settimeout(DEADLINE_S)
        port = server.getsockname()[1]
        collector = Collector()
        reader = LineReader(f"socket://127.0.0.1:{port}", "dgps", collector.on_line,
                            collector.on_event, backoff_initial_s=0.02, backoff_max_s=0.1).start()
        try:
            first, _ = server.accept()
            with first:
                # pyserial discards what arrived while it was opening: send once it is open
                collector.wait_event("dgps.opened")
                first.sendall(SENTENCES[0] + SENTENCES[1])
                collector.wait_lines(2)
            collector.wait_event("dgps.lost")  # the peer closed: EOF
            second, _ = server.accept()
            with second:
                collector.wait_event("dgps.reopened")
                second.sendall(SENTENCES[2])
                collector.wait_lines(3)
        finally:
            # pyserial's socket:// close() pauses 0.3 s itself, on top of the read timeout
            assert reader.stop(timeout_s=DEADLINE_S)
    assert [line for _, line in collector.lines] == [s.rstrip(b"\r\n") for s in SENTENCES[:3]]
    assert reader.stats.losses >= 1 and reader.stats.reconnects >= 1


# -- LineWriter with nobody reading ------------------------------------------------------------

def test_udp_send_to_a_port_nobody_listens_on_does_not_raise() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    # nobody listens there now; loopback answers with ICMP port unreachable
    with LineWriter(f"udpout://127.0.0.1:{port}") as writer:
        for _ in range(5):
            writer.write(SENTENCES[0])
    assert writer.written_bytes + writer.dropped_bytes == 5 * len(SENTENCES[0])


@pytest.mark.parametrize("side", ["master", "slave"])
def test_pty_with_nobody_reading_drops_and_counts_instead_of_blocking(side: str) -> None:
    """A stand-in on a pty master (new_pty) or a device path (pyserial); the other end unread."""
    if side == "master":
        writer, peer_fds = LineWriter.new_pty(), []
    else:
        peer_fds = list(raw_pty())
        writer = LineWriter(os.ttyname(peer_fds[1]))
    chunk = b"".join(SENTENCES)
    try:
        for _ in range(10_000):  # ~3.4 MB: far beyond any tty buffer
            writer.write(chunk)
            if writer.dropped_bytes:
                break
    finally:
        writer.close()
        for fd in peer_fds:
            os.close(fd)
    assert writer.dropped_bytes > 0
    assert 0 < writer.written_bytes < 10_000 * len(chunk)
