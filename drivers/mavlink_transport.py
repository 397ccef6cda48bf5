"""MAVLink 2 connections for the actuator link: opening a URL, binding, reading everything available.

URLs are pymavlink's: ``udpin:HOST:PORT`` (listen on HOST), ``udpout:HOST:PORT`` (send to),
``tcp:HOST:PORT`` (connect), ``tcpin:HOST:PORT`` (listen for one client), or a serial device with its
baud rate as ``/dev/ttyUSB0?baud=57600`` or ``/dev/ttyUSB0,57600`` (57600, the SiK telemetry radio's
rate, if absent).

pymavlink picks the wire version from the environment variable MAVLINK20 when ``mavutil`` is imported
(and when ``set_dialect`` runs), and the dialect from MAVLINK_DIALECT. This module sets MAVLINK20=1
before importing mavutil (process-wide) and selects the **ardupilotmega** dialect; every connection
it opens is checked to speak "2.0" with that dialect's parser.

Binding: no socket listens on or sends from all interfaces unless the URL asks for it
(``udpin:0.0.0.0:P``, ``tcpin:0.0.0.0:P``). ``udpout`` and ``tcp`` sockets are bound to
``local_address`` before they send or connect, or, when none is given, to the address the kernel
routes to the peer from (127.0.0.1 for a loopback peer). A ``udpout`` socket is also *connected* to
its peer, so the kernel delivers only the peer's datagrams. On ``udpin`` the socket sends to one
address only, :attr:`UdpConnection.peer`, which the link sets to the pinned vehicle's address
(pymavlink's own udpin sends to every address that ever sent it a datagram).

Reading (:func:`read_available`) drains everything the connection has, every datagram or every
byte, up to a time budget, and returns the messages with the address each came from, so a burst is
consumed in one wake-up and the newest state wins. On UDP a datagram is a unit: the parser starts
clean for each one, so garbage cannot swallow the next datagram's packet, and a datagram without a
MAVLink start byte costs one ``bytes.find``, not one BAD_DATA message per byte.

Floods: a UDP socket's receive buffer is asked for :data:`UDP_RECEIVE_BUFFER_BYTES` (4 MiB: about
two seconds of a 1 900 datagram/s flood; the kernel's default of ~200 kB held a tenth of a
second, behind which the vehicle's heartbeats were dropped), and a connection's ``accept``
(set by the link once it has pinned its vehicle: :func:`may_concern`) sets aside a datagram before
it is parsed, for the cost of a header peek, counting it in ``set_aside``.
"""
from __future__ import annotations

import errno
import os
import socket
import time
from collections.abc import Callable
from typing import Any

os.environ["MAVLINK20"] = "1"  # before mavutil: pymavlink reads it at import and in set_dialect

from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink2  # noqa: E402

from drivers.endpoint import standard_baud  # noqa: E402

DIALECT = "ardupilotmega"
mavutil.set_dialect(DIALECT)  # in case mavutil was imported before MAVLINK20 was set

DEFAULT_SERIAL_BAUD = 57600
UDP_MAX_DATAGRAM = 65535
UDP_RECEIVE_BUFFER_BYTES = 4 * 1024 * 1024
"""What a UDP connection asks for its receive buffer (SO_RCVBUFFORCE where permitted, else
SO_RCVBUF, which the kernel caps at net.core.rmem_max)."""
READ_BUDGET_S = 0.05
"""Longest one wake-up spends reading (s); what is left is read after the sends that are due."""
TCP_CONNECT_TIMEOUT_S = 2.0
_MAGIC = (bytes([mavlink2.PROTOCOL_MARKER_V2]), bytes([mavlink2.PROTOCOL_MARKER_V1]))


def parse_url(url: str) -> tuple[str, int | None]:
    """(pymavlink device, serial baud or None) of a link URL; ValueError for a form we do not take."""
    for prefix in ("udpin:", "udpout:", "tcp:", "tcpin:"):
        if url.startswith(prefix):
            host, _, port = url[len(prefix):].rpartition(":")
            if not host or not port.isdigit():
                raise ValueError(f"{url!r}: expected {prefix}HOST:PORT")
            return url, None
    if "://" in url or not url:
        raise ValueError(f"{url!r}: expected udpin:/udpout:/tcp:/tcpin:HOST:PORT or a serial device")
    device, baud = url, str(DEFAULT_SERIAL_BAUD)
    if "?baud=" in url:
        device, _, baud = url.partition("?baud=")
    elif "," in url:
        device, _, baud = url.rpartition(",")
    if not baud.isdigit():
        raise ValueError(f"{url!r}: baud {baud!r} is not a number")
    return device, standard_baud(url, int(baud))


def _host_port(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    return host, int(port)


def route_source_address(host: str, port: int) -> str:
    """The local address the kernel sends from to reach host:port (no packet is sent)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.connect((host, port))
        return probe.getsockname()[0]


class UdpConnection(mavutil.mavfile):
    """A UDP MAVLink connection that binds where it is told and sends to one peer only.

    ``udpin``: bound to the URL's host and port; ``peer`` None until set (the link sets it to the
    pinned vehicle's address; until then nothing is sent and ``unsent`` counts). ``udpout``: bound
    to the local address, connected to the URL's host and port (``peer``). ``sender``: the address
    of the last datagram read.
    """

    def __init__(self, url: str, local_address: str | None, source_system: int,
                 source_component: int) -> None:
        mode, _, rest = url.partition(":")
        host, port = _host_port(rest)
        self.listening = mode == "udpin"
        self.port = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            if self.listening:
                self.port.bind((host, port))   # no SO_REUSEADDR: a second listener is an error
                self.peer: tuple[str, int] | None = None
            else:
                peer = (socket.gethostbyname(host), port)
                self.port.bind((local_address or route_source_address(*peer), 0))
                self.port.connect(peer)
                self.peer = peer
            self.port.setblocking(False)
        except OSError:
            self.port.close()
            raise
        self.receive_buffer_bytes = enlarge_receive_buffer(self.port, UDP_RECEIVE_BUFFER_BYTES)
        self.sender: tuple[str, int] | None = None
        self.unsent = 0
        self.send_errors = 0
        self.accept: Callable[[bytes, tuple[str, int] | None], bool] | None = None
        self.set_aside = 0  # datagrams accept() refused, unparsed
        mavutil.mavfile.__init__(self, self.port.fileno(), url, source_system=source_system,
                                 source_component=source_component, input=self.listening)

    @property
    def local_address(self) -> tuple[str, int]:
        return self.port.getsockname()

    def close(self) -> None:
        self.port.close()

    def recv(self, n: int | None = None) -> bytes:
        """One datagram (b"" when none is waiting); its address in ``sender``."""
        try:
            data, self.sender = self.port.recvfrom(UDP_MAX_DATAGRAM)
        except (BlockingIOError, InterruptedError, ConnectionRefusedError):
            return b""
        return data

    def write(self, buf: bytes) -> None:
        if self.peer is None:
            self.unsent += 1
            return
        try:
            if self.listening:
                self.port.sendto(buf, self.peer)
            else:
                self.port.send(buf)
        except OSError:  # no route, refused, full buffer: this packet is lost; commands are resent
            self.send_errors += 1


def enlarge_receive_buffer(sock: socket.socket, size_bytes: int) -> int:
    """Ask for a receive buffer of size_bytes (beyond rmem_max where the process may); the size the
    kernel gave (it reports twice what it books for its own overhead)."""
    for option in (getattr(socket, "SO_RCVBUFFORCE", None), socket.SO_RCVBUF):
        if option is None:
            continue
        try:
            sock.setsockopt(socket.SOL_SOCKET, option, size_bytes)
            break
        except OSError:  # SO_RCVBUFFORCE needs CAP_NET_ADMIN
            continue
    return sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)


HEARTBEAT_ID = 0


def may_concern(data: bytes, ids: tuple[int, int]) -> bool:
    """Whether a datagram from an address other than the pinned vehicle's may matter to the link:
    its first packet is a HEARTBEAT (a second vehicle, the vehicle from a new address) or carries
    the vehicle's ids (system, component: forged or re-routed), or it does not start as MAVLink
    (the parser counts it as bad data). Read from the header alone (MAVLink 2: ids at bytes 5-6,
    message id at 7-9; MAVLink 1: 3-4 and 5), so a flood of other systems' traffic costs a peek."""
    if len(data) >= 10 and data[0] == mavlink2.PROTOCOL_MARKER_V2:
        return (data[7] | data[8] << 8 | data[9] << 16) == HEARTBEAT_ID or (data[5], data[6]) == ids
    if len(data) >= 6 and data[0] == mavlink2.PROTOCOL_MARKER_V1:
        return data[5] == HEARTBEAT_ID or (data[3], data[4]) == ids
    return True


class TcpClient(mavutil.mavtcp):
    """pymavlink's TCP client, bound to the local address, connecting once with a timeout; EOF and
    reset raise, so the link reopens it with back-off (pymavlink's own reconnect sleeps and prints)."""

    def __init__(self, device: str, local_address: str | None, **ids: Any) -> None:
        self._local_address = local_address
        super().__init__(device, retries=0, **ids)

    def do_connect(self) -> None:
        self.port = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        try:
            local = self._local_address or route_source_address(*self.destination_addr)
            self.port.bind((local, 0))
            self.port.settimeout(TCP_CONNECT_TIMEOUT_S)
            self.port.connect(self.destination_addr)
        except OSError:
            self.port.close()
            raise
        self.port.setblocking(False)
        self.port.setsockopt(socket.SOL_TCP, socket.TCP_NODELAY, 1)

    def handle_eof(self) -> None:
        raise ConnectionResetError(errno.ECONNRESET, "EOF on TCP socket")

    def handle_disconnect(self) -> None:
        raise ConnectionResetError(errno.ECONNRESET, "TCP connection reset by peer")

    @property
    def local_address(self) -> tuple[str, int]:
        return self.port.getsockname()


class TcpServer(mavutil.mavtcpin):
    """pymavlink's TCP listener, but a client's EOF frees the slot for the next client.

    (pymavlink's keeps the dead socket, whose EOF keeps select() readable: a busy loop.)
    """

    def recv(self, n: int | None = None) -> bytes:
        if self.port is None:
            try:
                self.port, _ = self.listen.accept()
            except OSError:
                return b""
            self.port.setsockopt(socket.SOL_TCP, socket.TCP_NODELAY, 1)
            self.port.setblocking(False)
            self.fd = self.port.fileno()
        try:
            data = self.port.recv(n if n is not None else self.mav.bytes_needed())
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError:
            data = b""
        if not data:
            self._drop_client()
        return data

    def write(self, buf: bytes) -> None:
        if self.port is None:
            return
        try:
            self.port.send(buf)
        except (BlockingIOError, InterruptedError):
            pass  # a full send buffer drops this packet; commands are resent
        except OSError:
            self._drop_client()

    def _drop_client(self) -> None:
        if self.port is not None:
            self.port.close()
        self.port = None
        self.fd = self.listen.fileno()

    @property
    def local_address(self) -> tuple[str, int]:
        return self.listen.getsockname()


def open_mavlink(url: str, system_id: int, component_id: int,
                 local_address: str | None = None) -> mavutil.mavfile:
    """Open a MAVLink 2 connection (ardupilotmega dialect) for a URL of :func:`parse_url`'s forms,
    bound as the module docstring says."""
    if mavutil.mavlink is not mavlink2:
        mavutil.set_dialect(DIALECT)
    device, baud = parse_url(url)
    ids = dict(source_system=system_id, source_component=component_id)
    if device.startswith("tcp:"):
        conn = TcpClient(device[4:], local_address, **ids)
    elif device.startswith("tcpin:"):
        conn = TcpServer(device[6:], **ids)
    elif device.startswith("udp"):
        conn = UdpConnection(device, local_address, system_id, component_id)
    else:
        conn = mavutil.mavserial(device, baud=baud, **ids)
    if conn.WIRE_PROTOCOL_VERSION != "2.0" or not isinstance(conn.mav, mavlink2.MAVLink):
        conn.close()
        raise RuntimeError(f"{url}: pymavlink did not open a MAVLink 2 {DIALECT} connection")
    conn.mav.robust_parsing = True  # bad bytes become BAD_DATA messages, never exceptions
    return conn


def _reset_parser(mav: mavlink2.MAVLink) -> bytes:
    """Drop the parser's partial packet (returned) so the next datagram starts clean."""
    left = bytes(mav.buf[mav.buf_index:])
    mav.buf = bytearray()
    mav.buf_index = 0
    mav.expected_length = mavlink2.HEADER_LEN_V1 + 2
    mav.have_prefix_error = False
    return left


def _parse_datagram(mav: mavlink2.MAVLink, data: bytes) -> list[Any]:
    starts = [i for i in (data.find(m) for m in _MAGIC) if i >= 0]
    if not starts:
        return [mavlink2.MAVLink_bad_data(bytearray(data[:64]), "no MAVLink start byte in datagram")]
    messages: list[Any] = []
    first = min(starts)
    if first:
        messages.append(mavlink2.MAVLink_bad_data(bytearray(data[:first]), "Bad prefix"))
    messages += mav.parse_buffer(data[first:]) or []
    left = _reset_parser(mav)
    if left:
        messages.append(mavlink2.MAVLink_bad_data(bytearray(left), "packet cut at datagram end"))
    return messages


def read_available(conn: mavutil.mavfile, budget_s: float = READ_BUDGET_S,
                   clock=time.monotonic) -> tuple[list[tuple[Any, Any]], bool]:
    """Every message the connection has now, as (message, sender address or None), and whether
    more may be waiting (the time budget ran out). Raises what the transport raises (EOF, reset)."""
    out: list[tuple[Any, Any]] = []
    deadline = clock() + budget_s
    datagrams = isinstance(conn, UdpConnection)
    while True:
        data = conn.recv(UDP_MAX_DATAGRAM)
        if not data:
            if not datagrams:  # a stream may hold a whole packet in the parser's buffer still
                out += [(msg, None) for msg in conn.mav.parse_buffer(b"") or []]
            return out, False
        if datagrams:
            sender = conn.sender
            if conn.accept is not None and not conn.accept(data, sender):
                conn.set_aside += 1
            else:
                out += [(msg, sender) for msg in _parse_datagram(conn.mav, data)]
        else:
            out += [(msg, None) for msg in conn.mav.parse_buffer(data) or []]
        if clock() >= deadline:
            return out, True
