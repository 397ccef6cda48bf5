"""Bytes off the wire, off the loop's thread: a line reader that survives unplugging, and a writer.

:class:`LineReader` owns one daemon thread per device. It opens the endpoint (pyserial
``serial_for_url`` for device paths and pyserial URLs, a bound UDP socket for ``udp://``), reads
whatever has arrived, stamps it ``t_s = clock()`` the moment the read returns (before any
splitting, so framing work never shifts a stamp), frames it with :class:`drivers.lines.LineSplitter`
and calls ``on_line(t_s, line)`` once per complete sentence. All lines completed by one read share
its stamp: the arrival time of the chunk that carried their LF.

Losing the device (an unplugged USB adapter, a closed pseudo-terminal, EOF on a TCP socket, any
read error) never ends the thread: it closes the port, reports ``lost`` and tries to reopen the
same endpoint after waits of ``backoff_initial_s``, doubling up to ``backoff_max_s``
(:func:`backoff_delays`: 0.1, 0.2, 0.4, 0.8, 1.6, 2.0, 2.0 ... s by default), so a device that
re-enumerates is picked up within ``backoff_max_s`` of reappearing, at a cost of one open attempt
per ``backoff_max_s`` while it is away. The back-off restarts from ``backoff_initial_s`` only after
a reopened connection has delivered a line, so a port that opens but fails at once cannot flood
the log with lost/reopened pairs. A device path is reopened by name, so a symlink that udev (or a
test) repoints at a new device is followed.

Events go to ``on_event(level, name, message)`` with level one of debug/info/warning/error (the
keys of hil.core.records.LOG_LEVEL) and name ``"<reader name>.<kind>"``, kind one of :data:`EVENT_KINDS`:
``opened`` (first successful open), ``open_failed`` (the first open failed; retrying),
``lost``, ``reconnect_attempt`` (an open attempt failed; the message names the error and the next
wait), ``reopened`` (open again after a loss), ``callback_failed`` (on_line raised; reported once,
then only counted) and ``closed`` (the thread ends after stop()).

Both callbacks run on the reader's thread: they must be quick and thread-safe (append to a queue).

UDP senders: ``allowed_senders`` ("HOST" or "HOST:PORT" strings; the devices file's
``allowed_senders``) limits a udp:// reader to those sources; other datagrams are dropped unread and
counted (``foreign_datagrams``). Empty: any sender, as before.

UDP framing: a datagram is a unit of its own (senders put whole sentences in one datagram, and
datagrams from different senders or reordered ones must not be glued together), so the end of a
datagram ends its last sentence even without CR LF.

:class:`LineWriter` is the other end, for the stand-in devices: non-blocking writes to a serial
port or pseudo-terminal, ``sendto`` for ``udpout://``. With nobody reading, bytes that do not fit
are dropped and counted, never blocking the simulator and never raising.
"""
from __future__ import annotations

import os
import socket
import threading
import time
import tty
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import serial

from drivers.backoff import backoff_delays
from drivers.endpoint import Endpoint, parse_endpoint
from drivers.lines import LineSplitter

EVENT_KINDS = ("opened", "open_failed", "lost", "reconnect_attempt", "reopened",
               "callback_failed", "closed")

READ_TIMEOUT_S = 0.05
"""Longest a read blocks, s: bounds how long stop() waits for the thread (<= 0.5 s required; a
socket:// close adds pyserial's own 0.3 s pause), at 20 idle wake-ups a second per reader."""

MAX_CHUNK_BYTES = 65536
"""Largest read: a UDP datagram's maximum payload, far above any serial backlog."""

LineCallback = Callable[[float, bytes], None]
EventCallback = Callable[[str, str, str], None]


@dataclass(frozen=True)
class ReaderStats:
    """Counters of one reader since it was created, over all its connections.

    ``bytes``: received; ``chunks``: reads (datagrams on UDP) that returned data; ``lines``:
    delivered to on_line; ``garbage``/``garbage_bytes``/``overlong``: dropped by the splitter,
    plus one garbage run for a sentence cut short by a loss; ``losses``: connections lost;
    ``reconnects``: successful reopens; ``failed_opens``: open attempts that failed;
    ``callback_errors``: exceptions raised by on_line; ``foreign_datagrams``: UDP datagrams from a
    sender not in ``allowed_senders``, dropped.
    """
    bytes: int = 0
    chunks: int = 0
    lines: int = 0
    garbage: int = 0
    garbage_bytes: int = 0
    overlong: int = 0
    losses: int = 0
    reconnects: int = 0
    failed_opens: int = 0
    callback_errors: int = 0
    foreign_datagrams: int = 0


class _Connection(Protocol):
    datagrams: bool
    description: str

    def read(self) -> bytes: ...

    def close(self) -> None: ...


class _SerialConnection:
    """A pyserial port: one blocking read(1) (up to the read timeout), then whatever is waiting."""
    datagrams = False

    def __init__(self, endpoint: Endpoint, read_timeout_s: float) -> None:
        self._port = serial.serial_for_url(endpoint.device, baudrate=endpoint.baud,
                                           timeout=read_timeout_s)
        self.description = f"{endpoint.device} at {endpoint.baud} baud"

    def read(self) -> bytes:
        chunk = self._port.read(1)
        # then drain what is already there without blocking again; in_waiting is the byte count
        # on a device, but only 0 or 1 (readable or not) on socket://, hence the loop
        while chunk and len(chunk) < MAX_CHUNK_BYTES and (waiting := self._port.in_waiting):
            chunk += self._port.read(min(waiting, MAX_CHUNK_BYTES - len(chunk)))
        return chunk

    def close(self) -> None:
        self._port.close()


def sender_matches(allowed: tuple[str, ...], address: tuple) -> bool:
    """True when a datagram's source (host, port, ...) is one of "HOST" or "HOST:PORT" (any when
    allowed is empty)."""
    if not allowed:
        return True
    host, port = address[0], address[1]
    return any(entry == host or entry == f"{host}:{port}" or entry == f"[{host}]:{port}"
               for entry in allowed)


class _UdpConnection:
    """A bound UDP socket; each read is one datagram, from an allowed sender (others counted in
    ``foreign`` and dropped)."""
    datagrams = True

    def __init__(self, endpoint: Endpoint, read_timeout_s: float,
                 allowed_senders: tuple[str, ...] = ()) -> None:
        self.allowed_senders = allowed_senders
        self.foreign = 0
        family = socket.AF_INET6 if ":" in endpoint.host else socket.AF_INET
        # No SO_REUSEADDR: on Linux it would let a second listener share the port and silently
        # take half of the datagrams; a busy port is an open failure, retried with back-off.
        self._socket = socket.socket(family, socket.SOCK_DGRAM)
        try:
            self._socket.bind((endpoint.host, endpoint.port))
            self._socket.settimeout(read_timeout_s)
        except OSError:
            self._socket.close()
            raise
        self.local_address = self._socket.getsockname()
        host = endpoint.host or "all interfaces"
        self.description = f"UDP {host} port {self.local_address[1]}"

    def read(self) -> bytes:
        try:
            data, address = self._socket.recvfrom(MAX_CHUNK_BYTES)
        except TimeoutError:
            return b""
        if not sender_matches(self.allowed_senders, address):
            self.foreign += 1
            return b""
        return data

    def close(self) -> None:
        self._socket.close()


def _open(endpoint: Endpoint, read_timeout_s: float,
          allowed_senders: tuple[str, ...] = ()) -> _SerialConnection | _UdpConnection:
    if endpoint.is_serial:
        return _SerialConnection(endpoint, read_timeout_s)
    if endpoint.kind == "udp":
        return _UdpConnection(endpoint, read_timeout_s, allowed_senders)
    raise ValueError(f"endpoint {endpoint} sends ({endpoint.kind}://); a reader listens on udp://")


class LineReader:
    """Read one endpoint on a daemon thread; hand each complete line, stamped on arrival, to on_line.

    Parameters: ``endpoint`` (an :class:`Endpoint` or its string), ``name`` (the device, e.g.
    ``"dgps"``; prefixes event names and names the thread), ``on_line(t_s, line)`` with t_s in
    seconds of ``clock`` and line without CR LF, ``on_event(level, name, message)``, ``clock``
    (seconds; monotonic on the boat), ``backoff_initial_s``/``backoff_max_s`` (reopen waits, s),
    ``read_timeout_s`` (longest block in a read, s; bounds stop()).

    Call :meth:`start`, then :meth:`stop` (or use it as a context manager).
    """

    def __init__(self, endpoint: Endpoint | str, name: str, on_line: LineCallback,
                 on_event: EventCallback, clock: Callable[[], float] = time.monotonic,
                 backoff_initial_s: float = 0.1, backoff_max_s: float = 2.0,
                 read_timeout_s: float = READ_TIMEOUT_S,
                 allowed_senders: tuple[str, ...] = ()) -> None:
        self.endpoint = parse_endpoint(endpoint) if isinstance(endpoint, str) else endpoint
        self.allowed_senders = tuple(allowed_senders)
        if self.endpoint.kind == "udpout":
            raise ValueError(f"endpoint {self.endpoint} sends; a reader listens on udp://")
        if not 0.0 < read_timeout_s <= 0.4:
            raise ValueError(f"read_timeout_s {read_timeout_s} s must be in (0, 0.4] so that "
                             "stop() is prompt")
        backoff_delays(backoff_initial_s, backoff_max_s)  # validates now, not on the thread
        self.name = name
        self._on_line = on_line
        self._on_event = on_event
        self._clock = clock
        self._backoff = (backoff_initial_s, backoff_max_s)
        self._read_timeout_s = read_timeout_s
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"LineReader-{name}", daemon=True)
        self._lock = threading.Lock()
        self._counts: Counter[str] = Counter()
        self._splitter = LineSplitter()
        self._local_address: tuple | None = None
        self._live: _Connection | None = None

    # -- control, from any thread ------------------------------------------------------------
    def start(self) -> LineReader:
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 0.5) -> bool:
        """Ask the thread to end and wait up to timeout_s; True if it ended (port closed).

        An open in progress is not interruptible (a socket:// connect to an unreachable host can
        take pyserial's connect timeout); the thread then ends, and closes, as soon as it returns.
        """
        self._stopping.set()
        if self._thread.is_alive():
            self._thread.join(timeout_s)
        return not self._thread.is_alive()

    def is_alive(self) -> bool:
        return self._thread.is_alive()

    def __enter__(self) -> LineReader:
        return self.start()

    def __exit__(self, *exc_info: object) -> None:
        self.stop()

    @property
    def local_address(self) -> tuple | None:
        """The bound (host, port, ...) of a udp:// reader while open (port 0 resolved), else None."""
        return self._local_address

    @property
    def stats(self) -> ReaderStats:
        """A consistent snapshot of the counters."""
        with self._lock:
            counts = self._counts + self._splitter.counts
            counts["foreign_datagrams"] += getattr(self._live, "foreign", 0)
        return ReaderStats(**{field: counts[field] for field in ReaderStats.__dataclass_fields__})

    # -- the reader thread -------------------------------------------------------------------
    def _run(self) -> None:
        ever_opened = False
        failures = 0                            # failed opens since the last successful one
        delays: Iterator[float] | None = None   # the back-off sequence of the current outage
        wait_s: float | None = None             # None: open now
        while not self._stopping.is_set():
            if wait_s is not None and self._stopping.wait(wait_s):
                break
            try:
                connection = _open(self.endpoint, self._read_timeout_s, self.allowed_senders)
            except Exception as exc:  # any failure to open is retried, whatever raised it
                failures += 1
                with self._lock:
                    self._counts["failed_opens"] += 1
                delays = delays or backoff_delays(*self._backoff)
                wait_s = next(delays)
                if not ever_opened and failures == 1:
                    self._event("warning", "open_failed", f"cannot open {self.endpoint}: "
                                f"{_reason(exc)}; retrying in {wait_s:g} s")
                else:
                    self._event("info", "reconnect_attempt",
                                f"attempt {failures} to open {self.endpoint} failed: "
                                f"{_reason(exc)}; next in {wait_s:g} s")
                continue
            if isinstance(connection, _UdpConnection):
                self._local_address = connection.local_address
            if ever_opened:
                with self._lock:
                    self._counts["reconnects"] += 1
                self._event("info", "reopened", f"reopened {connection.description} after "
                            f"{failures + 1} attempt{'s' if failures else ''}")
            else:
                self._event("info", "opened", f"opened {connection.description}")
            ever_opened, failures = True, 0
            self._live = connection
            delivered, error = self._pump(connection)
            self._close(connection)
            if error is None:  # stopped
                break
            with self._lock:
                self._counts["losses"] += 1
            if delays is None or delivered:  # a connection that worked restarts the back-off
                delays = backoff_delays(*self._backoff)
            wait_s = next(delays)
            self._event("warning", "lost", f"lost {self.endpoint}: {_reason(error)}; "
                        f"reopening in {wait_s:g} s, back-off up to {self._backoff[1]:g} s")
        self._event("info", "closed", f"stopped reading {self.endpoint}")

    def _pump(self, connection: _Connection) -> tuple[bool, Exception | None]:
        """Read until stopped (error None) or the connection fails (the error); True if lines came."""
        delivered = False
        try:
            while not self._stopping.is_set():
                chunk = connection.read()
                if not chunk:
                    continue
                t_s = self._clock()
                with self._lock:
                    self._counts["bytes"] += len(chunk)
                    self._counts["chunks"] += 1
                    lines = self._splitter.feed(chunk)
                    if connection.datagrams and not chunk.endswith(b"\n"):
                        lines += self._splitter.feed(b"\n")
                for line in lines:
                    self._deliver(t_s, line)
                delivered = delivered or bool(lines)
        except Exception as exc:  # every read failure is a loss of the device, never fatal
            return delivered, exc
        return delivered, None

    def _deliver(self, t_s: float, line: bytes) -> None:
        try:
            self._on_line(t_s, line)
        except Exception as exc:  # a consumer bug must not take the device down with it
            with self._lock:
                self._counts["callback_errors"] += 1
                first = self._counts["callback_errors"] == 1
            if first:
                self._event("error", "callback_failed",
                            f"on_line raised {_reason(exc)}; further errors only counted")

    def _close(self, connection: _Connection) -> None:
        self._local_address = None
        with self._lock:
            self._counts["foreign_datagrams"] += getattr(connection, "foreign", 0)
            self._live = None
        try:
            connection.close()
        except Exception:  # closing a vanished device can fail; the fd is gone either way
            pass
        with self._lock:
            # a sentence cut short by the loss is garbage; the next connection starts clean
            retired = self._splitter
            self._splitter = LineSplitter()
            self._counts.update(retired.counts)
            if retired.pending_bytes:
                self._counts["garbage"] += 1
                self._counts["garbage_bytes"] += retired.pending_bytes

    def _event(self, level: str, kind: str, message: str) -> None:
        try:
            self._on_event(level, f"{self.name}.{kind}", message)
        except Exception:  # an event sink failing must not stop the reader; nothing to tell
            pass


def _reason(exc: BaseException) -> str:
    text = str(exc) or type(exc).__name__
    return " ".join(text.split())  # one line


class LineWriter:
    """Write bytes to a serial port, a pseudo-terminal or a UDP address, never blocking for long.

    For device paths the port's descriptor is non-blocking and written with ``os.write``: what the
    driver buffer cannot take is dropped. pyserial URLs (socket://, rfc2217://, loop://) are
    written through pyserial with ``write_timeout_s``; a timeout drops the whole write. UDP sends
    each write as one datagram with ``sendto``; an error (no route, a refused port) drops it.
    ``written_bytes`` and ``dropped_bytes`` count the outcome; write() never raises for I/O.

    :meth:`new_pty` makes a pseudo-terminal and writes to its master side: the stand-in device
    for a serial GNSS or gyrocompass, read by a LineReader on :attr:`device_path`.
    """

    def __init__(self, endpoint: Endpoint | str, write_timeout_s: float = 0.05) -> None:
        self._set_up(parse_endpoint(endpoint) if isinstance(endpoint, str) else endpoint)
        kind = self.endpoint.kind
        if kind == "udp":
            raise ValueError(f"endpoint {self.endpoint} listens; a writer sends with udpout://")
        if kind == "udpout":
            family = socket.AF_INET6 if ":" in self.endpoint.host else socket.AF_INET
            self._socket = socket.socket(family, socket.SOCK_DGRAM)
            self._address = (self.endpoint.host, self.endpoint.port)
        elif kind == "serial":
            # pyserial sets the line up (raw, baud); writes bypass it because its write() with
            # write_timeout=0 spins forever on a full buffer (EAGAIN is retried, not returned)
            self._port = serial.serial_for_url(self.endpoint.device, baudrate=self.endpoint.baud,
                                               timeout=0)
            self._fd = self._port.fileno()
            os.set_blocking(self._fd, False)
        else:
            self._port = serial.serial_for_url(self.endpoint.device, baudrate=self.endpoint.baud,
                                               timeout=0, write_timeout=write_timeout_s)

    def _set_up(self, endpoint: Endpoint) -> None:
        self.endpoint = endpoint
        self.device_path = endpoint.device
        self.written_bytes = 0
        self.dropped_bytes = 0
        self._fd: int | None = None
        self._slave_fd: int | None = None
        self._link: Path | None = None
        self._port: serial.SerialBase | None = None
        self._socket: socket.socket | None = None
        self._address: tuple[str, int] | None = None

    @classmethod
    def new_pty(cls, link: str | os.PathLike | None = None) -> LineWriter:
        """A new pseudo-terminal pair in raw mode; writes go to its master.

        The slave path (``/dev/pts/N``) is :attr:`device_path`, or ``link`` when given: a symlink
        made (or atomically repointed) there, as udev names a USB serial device. The slave is
        kept open too, so the pair stays up while a reader reconnects; close() removes both, and
        the link if it still points here, which a reader sees as the device unplugged.
        """
        master_fd, slave_fd = os.openpty()
        # raw: no echo back into the master and no CR/NL translation of the sentences
        tty.setraw(slave_fd)
        os.set_blocking(master_fd, False)
        slave_path = os.ttyname(slave_fd)
        writer = cls.__new__(cls)
        writer._set_up(parse_endpoint(slave_path))
        writer._fd, writer._slave_fd = master_fd, slave_fd
        if link is not None:
            writer._link = Path(link)
            temporary = writer._link.with_name(f"{writer._link.name}.{os.getpid()}.new")
            temporary.unlink(missing_ok=True)
            temporary.symlink_to(slave_path)
            os.replace(temporary, writer._link)  # atomic: a reader never sees the link missing
            writer.device_path = str(writer._link)
        return writer

    def write(self, data: bytes) -> int:
        """Send data now; return the number of bytes accepted (the rest is counted as dropped)."""
        accepted = 0
        try:
            if self._socket is not None:
                accepted = self._socket.sendto(data, self._address)
            elif self._fd is not None:
                accepted = os.write(self._fd, data)
            elif self._port is not None:
                accepted = self._port.write(data) or 0
        except (OSError, serial.SerialException):  # full buffer, nobody there: drop, carry on
            accepted = 0
        self.written_bytes += accepted
        self.dropped_bytes += len(data) - accepted
        return accepted

    def close(self) -> None:
        """Close the port or socket; for a pty also its slave side and link (the device goes)."""
        if self._link is not None:
            try:
                if os.readlink(self._link) == self.endpoint.device:
                    self._link.unlink()
            except OSError:
                pass
        if self._port is not None:
            self._port.close()
        elif self._fd is not None:
            os.close(self._fd)
        if self._slave_fd is not None:
            os.close(self._slave_fd)
        if self._socket is not None:
            self._socket.close()
        self._fd = self._slave_fd = self._port = self._socket = self._link = None

    def __enter__(self) -> LineWriter:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()
