"""MAVLink 2 message signing for the actuator link, with ArduPilot's key and link-id scheme.

The key is the 32-byte secret of ArduPilot's SETUP_SIGNING message (stored by the board in its
own storage; MAVProxy's ``signing setup PASSPHRASE`` makes it as SHA-256 of the passphrase and
sends it in SETUP_SIGNING). A key file (:func:`load_key`) holds it as 32 raw bytes, as 64 hex digits,
or as that passphrase on one line (hashed the same way; a file of exactly 32 bytes is raw), so the
file MAVProxy's user typed works.

Each signed packet carries the sender's link id (one byte: ArduPilot uses its channel number;
``signing_link_id`` in the devices file, default 0), a 48-bit timestamp in 10 µs units since
2015-01-01 00:00 UTC, and the first 6 bytes of SHA-256(key ‖ header ‖ payload ‖ CRC ‖ link id ‖
timestamp). A receiver keeps the newest timestamp per (link id, system, component) stream and
refuses an older or equal one (replay), and a new stream more than a minute behind its own clock.

With a key set (:func:`enable_signing`) every outgoing packet is signed and every incoming one must
be: unsigned packets and bad signatures are refused by the parser (BAD_DATA "Invalid signature"),
which the link counts as ``unsigned_refused`` or ``bad_signature``. pymavlink's own check stores a
stream's timestamp *before* it compares the signature, so one forged packet with a far-future
timestamp would make every genuine packet of that stream "old" afterwards; :func:`enable_signing`
installs a check that compares the signature first and only then accepts the timestamp.
"""
from __future__ import annotations

import hashlib
import hmac
import time
import types
from pathlib import Path
from typing import Any

KEY_BYTES = 32
SIGNING_EPOCH_UNIX_S = 1420070400
"""2015-01-01 00:00:00 UTC, MAVLink signing's time origin."""
NEW_STREAM_MAX_LAG = 6000 * 1000
"""A new stream's timestamp may be at most one minute (in 10 µs units) behind ours."""
IFLAG_SIGNED = 0x01


def key_from_bytes(data: bytes) -> bytes:
    """The 32-byte key of a key file's contents: 64 hex digits (whitespace around ignored), exactly
    32 raw bytes, or else a passphrase (stripped) whose SHA-256 is the key; ValueError if empty."""
    text = data.decode("utf-8", errors="replace").strip()
    if len(text) == 2 * KEY_BYTES and all(c in "0123456789abcdefABCDEF" for c in text):
        return bytes.fromhex(text)
    if len(data) == KEY_BYTES:
        return bytes(data)
    if not text:
        raise ValueError("the signing key file is empty")
    return hashlib.sha256(text.encode("utf-8")).digest()


def load_key(path: str | Path) -> bytes:
    """Read a signing key file (see :func:`key_from_bytes`); OSError/ValueError if it cannot."""
    return key_from_bytes(Path(path).read_bytes())


def signing_timestamp(unix_s: float | None = None) -> int:
    """Now (or unix_s) in MAVLink signing's 10 µs units since 2015."""
    now = time.time() if unix_s is None else unix_s
    return int(max(now - SIGNING_EPOCH_UNIX_S, 0.0) * 100_000)


def _check_signature(mav: Any, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
    """Signature first, then the stream's timestamp (see the module docstring)."""
    signing = mav.signing
    digest = hashlib.sha256(signing.secret_key + bytes(msgbuf[:-6])).digest()[:6]
    if not hmac.compare_digest(digest, bytes(msgbuf[-6:])):
        return False
    tlow, thigh = mav.mav_sign_unpacker.unpack(msgbuf[-12:-6])
    timestamp = tlow + (thigh << 32)
    stream = (msgbuf[-13], src_system, src_component)
    last = signing.stream_timestamps.get(stream)
    if last is not None and timestamp <= last:
        return False
    if last is None and timestamp + NEW_STREAM_MAX_LAG < signing.timestamp:
        return False
    signing.stream_timestamps[stream] = timestamp
    signing.timestamp = max(signing.timestamp, timestamp)
    return True


def enable_signing(mav: Any, key: bytes, link_id: int = 0) -> None:
    """Sign everything ``mav`` (a pymavlink MAVLink object) sends and refuse unsigned input."""
    if len(key) != KEY_BYTES:
        raise ValueError(f"a MAVLink signing key has {KEY_BYTES} bytes, not {len(key)}")
    if not 0 <= link_id <= 255:
        raise ValueError(f"link id {link_id} is not 0..255")
    mav.signing.secret_key = bytes(key)
    mav.signing.sign_outgoing = True
    mav.signing.allow_unsigned_callback = None   # with a key, pymavlink then refuses unsigned
    mav.signing.link_id = link_id
    mav.signing.timestamp = signing_timestamp()
    mav.check_signature = types.MethodType(_check_signature, mav)


def is_signature_refusal(msg: Any) -> bool:
    """True for the BAD_DATA pymavlink makes of a refused unsigned or badly signed packet."""
    return msg.get_type() == "BAD_DATA" and "signature" in str(getattr(msg, "reason", ""))


def refusal_kind(msg: Any) -> str:
    """"bad_signature" when the refused packet carried a signature, else "unsigned_refused"."""
    data = bytes(msg.data)
    signed = len(data) > 2 and data[0] == 0xFD and data[2] & IFLAG_SIGNED
    return "bad_signature" if signed else "unsigned_refused"
