"""Where a device's bytes come from, written as one string (a devices-file value or a CLI argument).

Accepted forms (:func:`parse_endpoint`):

=============================  =========  ====================================================
string                         kind       meaning
=============================  =========  ====================================================
``/dev/ttyUSB0?baud=38400``    serial     a serial device path (also relative, or ``COM3``);
                                          8 data bits, no parity, 1 stop bit (NMEA 0183)
``socket://host:port``         socket     pyserial raw TCP client (a serial-to-Ethernet box)
``rfc2217://host:port``        rfc2217    pyserial RFC 2217 (Telnet COM port control) client;
                                          the baud rate is set on the remote port
``loop://``                    loop       pyserial loopback (what is written is read back)
``udp://127.0.0.1:10110``      udp        listen for datagrams on that address;
                                          ``udp://:10110`` listens on all interfaces
``udpout://127.0.0.1:10110``   udpout     send datagrams there (the stand-in devices)
=============================  =========  ====================================================

The serial kinds take one option, ``?baud=N``. Its default is 4800 baud, the NMEA 0183 rate
(IEC 61162-1); high-rate GNSS receivers and gyrocompasses are commonly set to 38400 (IEC 61162-2)
and must say so. No other option is accepted, so that a typo fails at parse time rather than when
the boat is on the water. 10110 is the IANA port for NMEA 0183 over UDP/TCP ("nmea-0183").
Port 0 is accepted for ``udp://`` only: the operating system picks a free port (tests).
"""
from __future__ import annotations

from dataclasses import dataclass
from urllib.parse import parse_qsl, urlsplit

NMEA_DEFAULT_BAUD = 4800
STANDARD_BAUD_RATES = (110, 300, 600, 1200, 2400, 4800, 9600, 14400, 19200, 38400, 57600, 115200,
                       230400, 460800, 500000, 576000, 921600, 1000000, 1500000, 2000000, 3000000,
                       4000000)
"""The rates a serial port is set to (termios' standard set up to 4 Mbit/s; NMEA 0183 is 4800,
NMEA 0183-HS 38400, a MAVLink telemetry radio 57600, a USB autopilot 115200)."""
"""Baud rate when none is given: NMEA 0183 / IEC 61162-1 standard rate."""

SERIAL_KINDS = ("serial", "socket", "rfc2217", "loop")
"""Kinds opened with pyserial's ``serial_for_url``."""

UDP_KINDS = ("udp", "udpout")

_NETWORK_SCHEMES = ("socket", "rfc2217", "udp", "udpout")
_MAX_PORT = 65535


@dataclass(frozen=True)
class Endpoint:
    """One parsed endpoint string; ``text`` is the string as given, for messages and logs.

    ``device`` is what pyserial opens (a path or a pyserial URL without our ``baud`` option) for
    the serial kinds, empty for UDP. ``host``/``port`` are set for the network kinds; an empty host
    on ``udp`` means all interfaces. ``baud`` is in bit/s for the serial kinds, None for UDP.
    """
    kind: str
    text: str
    device: str = ""
    host: str = ""
    port: int = 0
    baud: int | None = None

    @property
    def is_serial(self) -> bool:
        """True when opened through pyserial (a device path or a pyserial URL)."""
        return self.kind in SERIAL_KINDS

    def __str__(self) -> str:
        return self.text


def parse_endpoint(text: str) -> Endpoint:
    """Parse one endpoint string; raise ValueError naming the string and what is wrong with it."""
    stripped = text.strip() if isinstance(text, str) else text
    if not isinstance(stripped, str) or not stripped:
        raise ValueError(f"bad endpoint {text!r}: empty (expected a device path or a URL such as "
                         "udp://:10110)")
    if "://" not in stripped:
        return _parse_device_path(stripped)
    scheme = stripped.split("://", 1)[0].lower()
    if scheme == "loop":
        return _parse_loop(stripped)
    if scheme in _NETWORK_SCHEMES:
        return _parse_network(stripped, scheme)
    known = ", ".join(f"{kind}://" for kind in ("socket", "rfc2217", "loop", "udp", "udpout"))
    raise ValueError(f"bad endpoint {stripped!r}: unknown scheme {scheme!r} (expected a device "
                     f"path or one of {known})")


def _parse_device_path(text: str) -> Endpoint:
    path, _, query = text.partition("?")
    if not path:
        raise ValueError(f"bad endpoint {text!r}: no device path before '?'")
    baud = _baud_option(text, query)
    return Endpoint(kind="serial", text=text, device=path, baud=baud)


def _parse_loop(text: str) -> Endpoint:
    url, _, query = text.partition("?")
    if url.lower() != "loop://":
        raise ValueError(f"bad endpoint {text!r}: loop:// takes no host, port or path")
    return Endpoint(kind="loop", text=text, device="loop://", baud=_baud_option(text, query))


def _parse_network(text: str, scheme: str) -> Endpoint:
    parts = urlsplit(text)
    if parts.path not in ("", "/") or parts.fragment:
        raise ValueError(f"bad endpoint {text!r}: unexpected path {parts.path!r} after host:port")
    if parts.username is not None or parts.password is not None:
        raise ValueError(f"bad endpoint {text!r}: user names and passwords are not supported")
    try:
        port = parts.port
    except ValueError:
        raise ValueError(f"bad endpoint {text!r}: port must be a number 0..{_MAX_PORT}") from None
    if port is None:
        raise ValueError(f"bad endpoint {text!r}: missing :port (e.g. {scheme}://127.0.0.1:10110)")
    host = parts.hostname or ""
    if not host and scheme != "udp":
        raise ValueError(f"bad endpoint {text!r}: missing host (only udp:// may omit it, "
                         "meaning all interfaces)")
    if port == 0 and scheme != "udp":
        raise ValueError(f"bad endpoint {text!r}: port 0 is only allowed for udp:// (listen on a "
                         "port the system picks)")
    if scheme in UDP_KINDS:
        if parts.query:
            raise ValueError(f"bad endpoint {text!r}: {scheme}:// takes no options")
        return Endpoint(kind=scheme, text=text, host=host, port=port)
    baud = _baud_option(text, parts.query)
    device = f"{scheme}://{parts.netloc}"
    return Endpoint(kind=scheme, text=text, device=device, host=host, port=port, baud=baud)


def _baud_option(text: str, query: str) -> int:
    """The ``baud`` option of a serial kind (default :data:`NMEA_DEFAULT_BAUD`)."""
    if not query:
        return NMEA_DEFAULT_BAUD
    try:
        options = parse_qsl(query, keep_blank_values=True, strict_parsing=True)
    except ValueError:
        raise ValueError(f"bad endpoint {text!r}: cannot read options {query!r} "
                         "(expected baud=N)") from None
    names = [name for name, _ in options]
    unknown = sorted(set(names) - {"baud"})
    if unknown:
        raise ValueError(f"bad endpoint {text!r}: unknown option {unknown[0]!r} (only baud=N)")
    if len(names) > 1:
        raise ValueError(f"bad endpoint {text!r}: baud given more than once")
    value = options[0][1]
    if not value.isdigit() or int(value) <= 0:
        raise ValueError(f"bad endpoint {text!r}: baud must be a positive whole number, "
                         f"not {value!r}")
    return standard_baud(text, int(value))


def standard_baud(text: str, baud: int) -> int:
    """baud if it is one of :data:`STANDARD_BAUD_RATES`, else ValueError naming the endpoint."""
    if baud not in STANDARD_BAUD_RATES:
        shown = str(baud) if len(str(baud)) <= 12 else f"{str(baud)[:12]}..."
        raise ValueError(f"bad endpoint {text[:80]!r}: baud {shown} is not a standard rate "
                         f"({', '.join(map(str, STANDARD_BAUD_RATES))})")
    return baud
