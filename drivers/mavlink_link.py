"""MAVLink actuator link: rudder and propeller commands to an autopilot board, its servo outputs back.

Usage::

    link = MavlinkActuatorLink("/dev/ttyACM0?baud=115200", ActuatorCalibration(), on_message, on_event)
    link.start()
    link.send_command(rudder_cmd_deg=5.0, propeller_cmd=318.0)   # every tick of the loop
    state = link.latest_state()                                   # hil.base.samples.ActuatorState | None
    link.stop()                                                   # midships, stop, close

Protocol: MAVLink 2, chosen explicitly. pymavlink picks the wire version from the environment variable
MAVLINK20 when ``mavutil`` is imported (and when ``set_dialect`` runs), and the dialect from
MAVLINK_DIALECT (default ``all`` in pymavlink 2.4.50). This module sets MAVLINK20=1 before importing
mavutil (process-wide: any other pymavlink user in the process speaks MAVLink 2 too) and then
selects the **ardupilotmega** dialect (ArduPilot's: the common set plus ArduPilot's
messages; the boat's board is an ArduPilot Rover), and every connection it opens is checked to speak
"2.0" with that dialect's parser.

URLs are pymavlink's: ``udpin:HOST:PORT`` (listen), ``udpout:HOST:PORT`` (send to), ``tcp:HOST:PORT``
(connect), ``tcpin:HOST:PORT`` (listen for one client), or a serial device with its baud rate as
``/dev/ttyUSB0?baud=57600`` or ``/dev/ttyUSB0,57600`` (57600, the SiK telemetry radio's rate, if absent).

We are a companion computer, not a ground station: heartbeats go out at 1 Hz as
MAV_TYPE_ONBOARD_CONTROLLER with MAV_AUTOPILOT_INVALID (the spec's value for components that are not
flight controllers), from system 255 (ArduPilot's default SYSID_MYGCS, which its RC_CHANNELS_OVERRIDE
handler requires) and component MAV_COMP_ID_ONBOARD_COMPUTER (191).

Link lost: no vehicle heartbeat for ``link_timeout_s`` (default 2.0 s, two missed heartbeats, so one
lost packet on a radio link is not an alarm; ArduPilot's own GCS failsafe waits 5 s). The link then
emits ``mavlink.link_lost`` and keeps going: heartbeats and commands are still sent, a stream transport
that failed (EOF, reset, unplugged device) is reopened with back-off 0.25 s doubling to 2 s, and the
first heartbeat after that emits ``mavlink.link_regained``. The vehicle is the first system whose
heartbeat is not a GCS's, an onboard controller's or a MAV_AUTOPILOT_INVALID component's, unless
``target_system`` names it.

Commands: ``send_command`` only stores the command and wakes the I/O thread (no I/O on the caller's
thread, so a blocking serial write can never stall the loop). The I/O thread sends each new command at
once, and resends the last one every :data:`RESEND_PERIOD_S` = 0.2 s (5 Hz) when the loop is slower:
ArduPilot drops overrides after RC_OVERRIDE_TIME = 3 s and the stand-in vehicle's watchdog fires after
0.5 s, so 0.2 s leaves two lost packets of margin before the tighter one. Method by calibration:

- ``rc_override``: RC_CHANNELS_OVERRIDE with the two PWM values; the other channels are "ignore",
  which the spec writes UINT16_MAX for channels 1-8 (0 would *release* them to the RC radio) and 0 for
  channels 9-18 (UINT16_MAX-1 would release them).
- ``actuator_target``: SET_ACTUATOR_CONTROL_TARGET, controls[channel-1] = the normalized value, the
  group's other controls neutral (0; the message has no "ignore" value).
- ``do_set_actuator``: COMMAND_LONG MAV_CMD_DO_SET_ACTUATOR, param(channel) = the normalized value,
  the other params NaN (ignore); param7 = the set index, one command per set of six actuators used.

Feedback: SERVO_OUTPUT_RAW (port 0; servo9..16 from the MAVLink 2 extension fields) or
ACTUATOR_OUTPUT_STATUS (actuator[channel-1], PWM µs as PX4 publishes it) from the vehicle, converted by
the calibration; a channel reading 0 is unused and gives no state. ``latest_state()`` stamps it with
its arrival time on ``clock``.

Logging: every message in and out goes to ``on_message(direction, t_s, fields)`` with direction "in" or
"out" and fields from ``msg.to_dict()`` (bytes shown as hex), for /mavlink/in and /mavlink/out; bad
packets (pymavlink's BAD_DATA: bad CRC, bad prefix, bad length) are counted, not logged, with an event
at most every 5 s. Messages of unknown id are counted and logged. Callbacks run on the I/O thread and
must be quick (a queue put); an exception from one is counted, never raised into the thread.
``on_event(level, name, message)``, level one of "debug", "info", "warning", "error".
"""
from __future__ import annotations

import errno
import math
import os
import select
import socket
import threading
import time
from collections import Counter
from typing import Any, Callable

os.environ["MAVLINK20"] = "1"  # before mavutil: pymavlink reads it at import and in set_dialect

from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink2  # noqa: E402

from drivers.endpoint import standard_baud
from drivers.calibration import ActuatorCalibration  # noqa: E402
from drivers.mavlink_gcs import GroundStationOutbox  # noqa: E402
from hil.base.samples import ActuatorState  # noqa: E402

DIALECT = "ardupilotmega"
mavutil.set_dialect(DIALECT)  # in case mavutil was imported before MAVLINK20 was set

HEARTBEAT_PERIOD_S = 1.0
RESEND_PERIOD_S = 0.2
DEFAULT_SERIAL_BAUD = 57600
BACKOFF_MIN_S = 0.25
BACKOFF_MAX_S = 2.0
BAD_DATA_EVENT_PERIOD_S = 5.0
UINT16_MAX = 65535

OnMessage = Callable[[str, float, dict[str, Any]], None]
OnEvent = Callable[[str, str, str], None]

_NOT_VEHICLE_TYPES = frozenset({mavlink2.MAV_TYPE_GCS, mavlink2.MAV_TYPE_ONBOARD_CONTROLLER,
                                mavlink2.MAV_TYPE_GIMBAL, mavlink2.MAV_TYPE_ADSB})


# --- transports -------------------------------------------------------------------------------------

class _TcpClient(mavutil.mavtcp):
    """pymavlink's TCP client, but EOF and reset raise, so the link reopens it with back-off.

    (pymavlink's own reconnect sleeps in the I/O thread and prints to stdout.)
    """

    def handle_eof(self) -> None:
        raise ConnectionResetError(errno.ECONNRESET, "EOF on TCP socket")

    def handle_disconnect(self) -> None:
        raise ConnectionResetError(errno.ECONNRESET, "TCP connection reset by peer")


class _TcpServer(mavutil.mavtcpin):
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


def open_mavlink(url: str, system_id: int, component_id: int) -> mavutil.mavfile:
    """Open a MAVLink 2 connection (ardupilotmega dialect) for a URL of :func:`parse_url`'s forms."""
    if mavutil.mavlink is not mavlink2:
        mavutil.set_dialect(DIALECT)
    device, baud = parse_url(url)
    ids = dict(source_system=system_id, source_component=component_id)
    if device.startswith("tcp:"):
        conn = _TcpClient(device[4:], retries=0, **ids)
    elif device.startswith("tcpin:"):
        conn = _TcpServer(device[6:], **ids)
    elif device.startswith("udp"):
        conn = mavutil.mavlink_connection(device, **ids)
    else:
        conn = mavutil.mavserial(device, baud=baud, **ids)
    if conn.WIRE_PROTOCOL_VERSION != "2.0" or not isinstance(conn.mav, mavlink2.MAVLink):
        conn.close()
        raise RuntimeError(f"{url}: pymavlink did not open a MAVLink 2 {DIALECT} connection")
    conn.mav.robust_parsing = True  # bad bytes become BAD_DATA messages, never exceptions
    return conn


def message_fields(msg: Any) -> dict[str, Any]:
    """msg.to_dict() with bytes-like values as hex strings, so the log can serialize every field."""
    fields = msg.to_dict()
    for key, value in fields.items():
        if isinstance(value, (bytes, bytearray)):
            fields[key] = bytes(value).hex()
    return fields


def is_vehicle_heartbeat(msg: Any) -> bool:
    """A heartbeat from a vehicle's autopilot (not a GCS, companion computer, gimbal or ADS-B)."""
    return msg.type not in _NOT_VEHICLE_TYPES and msg.autopilot != mavlink2.MAV_AUTOPILOT_INVALID


def feedback_pwm(msg: Any, channel: int) -> float | None:
    """PWM (µs) of a 1-based output channel in SERVO_OUTPUT_RAW / ACTUATOR_OUTPUT_STATUS, or None.

    None for other messages, another SERVO_OUTPUT_RAW port, or a channel reading 0 (unused).
    """
    mtype = msg.get_type()
    if mtype == "SERVO_OUTPUT_RAW":
        if msg.port != 0 or not 1 <= channel <= 16:
            return None
        value = getattr(msg, f"servo{channel}_raw", 0) or 0
    elif mtype == "ACTUATOR_OUTPUT_STATUS":
        if not 1 <= channel <= len(msg.actuator):
            return None
        value = msg.actuator[channel - 1]
    else:
        return None
    return float(value) if value and math.isfinite(value) else None


def command_messages(mav: mavlink2.MAVLink, calibration: ActuatorCalibration, target: tuple[int, int],
                     rudder_cmd_deg: float, propeller_cmd: float, time_usec: int) -> list[Any]:
    """The MAVLink message(s) that command rudder and propeller by the calibration's method."""
    system, component = target
    if calibration.method == "rc_override":
        channels = [UINT16_MAX] * 8 + [0] * 10  # "ignore" in both halves, see the module docstring
        channels[calibration.rudder.channel - 1] = calibration.rudder_deg_to_pwm(rudder_cmd_deg)
        channels[calibration.throttle.channel - 1] = calibration.propeller_to_pwm(propeller_cmd)
        return [mav.rc_channels_override_encode(system, component, *channels)]
    values = {calibration.rudder.channel: calibration.rudder_deg_to_normalized(rudder_cmd_deg),
              calibration.throttle.channel: calibration.propeller_to_normalized(propeller_cmd)}
    if calibration.method == "actuator_target":
        controls = [0.0] * 8
        for channel, value in values.items():
            controls[channel - 1] = value
        return [mav.set_actuator_control_target_encode(time_usec, calibration.control_group,
                                                       system, component, controls)]
    messages = []
    for set_index in sorted({(channel - 1) // 6 for channel in values}):
        params = [math.nan] * 6
        for channel, value in values.items():
            if (channel - 1) // 6 == set_index:
                params[(channel - 1) % 6] = value
        messages.append(mav.command_long_encode(system, component, mavlink2.MAV_CMD_DO_SET_ACTUATOR,
                                                0, *params, float(set_index)))
    return messages


# --- the link ---------------------------------------------------------------------------------------

class MavlinkActuatorLink:
    """Commands and feedback over one MAVLink connection, all I/O on one background thread.

    ``start()`` opens the connection (retrying with back-off if it cannot) and starts the thread;
    ``stop()`` commands rudder midships and propeller stop once more, then closes. ``counts`` holds
    "in", "out", "bad_data", "unknown", "heartbeats_in", "heartbeats_out", "io_errors",
    "callback_errors", "invalid_commands". ``target_system``/``target_component`` default to the
    first vehicle heard (commands before that go to system 1, component 1).
    """

    def __init__(self, url: str, calibration: ActuatorCalibration, on_message: OnMessage,
                 on_event: OnEvent, clock: Callable[[], float] = time.monotonic,
                 link_timeout_s: float = 2.0, system_id: int = 255,
                 component_id: int = mavlink2.MAV_COMP_ID_ONBOARD_COMPUTER,
                 target_system: int | None = None, target_component: int | None = None) -> None:
        parse_url(url)  # a bad URL is a configuration error: fail now, not in the thread
        if not link_timeout_s > HEARTBEAT_PERIOD_S:
            raise ValueError(f"link timeout {link_timeout_s} s must exceed the heartbeat period")
        self.url = url
        self.calibration = calibration
        self.link_timeout_s = link_timeout_s
        self.system_id = system_id
        self.component_id = component_id
        self.counts: Counter[str] = Counter()
        self._on_message = on_message
        self._on_event = on_event
        self._clock = clock
        self._target_fixed = target_system is not None
        self._target = (target_system if target_system is not None else 1,
                        target_component if target_component is not None else 1)
        self._lock = threading.Lock()
        self._command: tuple[float, float] | None = None
        self._command_new = False
        self._state: ActuatorState | None = None
        self._last_heartbeat_in_s: float | None = None
        self._link_up = False
        self._lost_reported = False
        self._stopping = threading.Event()
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._wake_w.setblocking(False)
        self._thread: threading.Thread | None = None
        self._conn: mavutil.mavfile | None = None
        self._started_s = 0.0
        self._next_heartbeat_s = 0.0          # both reset each time a connection opens
        self._last_command_out_s = -math.inf
        self._last_bad_event_s = -math.inf
        self.ground_station = GroundStationOutbox()  # texts and values for the GCS (mavlink_gcs.py)

    # --- the loop's side: cheap, non-blocking -----------------------------------------------------

    def start(self) -> "MavlinkActuatorLink":
        """Start the I/O thread (it opens the connection); returns self."""
        if self._thread is None:
            self._started_s = self._clock()
            self._thread = threading.Thread(target=self._run, name=f"mavlink {self.url}", daemon=True)
            self._thread.start()
        return self

    def send_command(self, rudder_cmd_deg: float, propeller_cmd: float) -> None:
        """Queue the latest command (deg, + bow to port; propeller units). Never blocks or raises.

        A non-finite value is replaced by the safe command (midships, stop) and an event.
        """
        if not (math.isfinite(rudder_cmd_deg) and math.isfinite(propeller_cmd)):
            self.counts["invalid_commands"] += 1
            self._event("error", "mavlink.invalid_command",
                        f"non-finite command rudder={rudder_cmd_deg} propeller={propeller_cmd}: "
                        "sending midships and stop")
            rudder_cmd_deg, propeller_cmd = 0.0, 0.0
        with self._lock:
            self._command = (float(rudder_cmd_deg), float(propeller_cmd))
            self._command_new = True
        self._wake()

    def latest_state(self) -> ActuatorState | None:
        """The last feedback (rudder deg, propeller units, arrival t_s), None before any."""
        with self._lock:
            return self._state

    def send_statustext(self, level: str, text: str) -> None:
        """Queue a text for the ground station: STATUSTEXT, severity from the event level, chunked
        when longer than 50 bytes (drivers/mavlink_gcs.py). Never blocks or raises."""
        self.ground_station.put_text(level, text)
        self._wake()

    def send_named_values(self, values: dict[str, float]) -> None:
        """Queue values for the ground station: one NAMED_VALUE_FLOAT each (names of 1-10 ASCII
        characters, else ValueError), stamped with the link's milliseconds since start."""
        self.ground_station.put_values(values)
        self._wake()

    @property
    def link_up(self) -> bool:
        """True while vehicle heartbeats arrive within link_timeout_s."""
        return self._link_up

    @property
    def target(self) -> tuple[int, int]:
        """(system, component) commands are addressed to."""
        return self._target

    def stop(self, timeout_s: float = 2.0) -> None:
        """Command midships and stop once more, close the connection, join the thread."""
        with self._lock:
            self._command = (0.0, 0.0)
            self._command_new = True
        self._stopping.set()
        self._wake()
        if self._thread is not None:
            self._thread.join(timeout_s)
        self._wake_r.close()
        self._wake_w.close()

    # --- the I/O thread ---------------------------------------------------------------------------

    def _run(self) -> None:
        backoff_s = BACKOFF_MIN_S
        failing = False
        while not self._stopping.is_set():
            if self._conn is None:
                try:
                    self._conn = open_mavlink(self.url, self.system_id, self.component_id)
                except Exception as exc:  # noqa: BLE001 - any open failure is retried
                    if not failing:
                        self._event("warning", "mavlink.open_failed", f"{self.url}: {exc}; retrying")
                    failing = True
                    self._check_link(self._clock())  # a lost link is reported while reopening too
                    self._stopping.wait(backoff_s)
                    backoff_s = min(2.0 * backoff_s, BACKOFF_MAX_S)
                    continue
                if failing:
                    self._event("info", "mavlink.opened", f"{self.url} open again")
                failing, backoff_s = False, BACKOFF_MIN_S
                self._next_heartbeat_s = self._clock()
                self._last_command_out_s = -math.inf
            try:
                self._service(self._conn)
            except Exception as exc:  # noqa: BLE001 - the thread must survive any I/O failure
                self.counts["io_errors"] += 1
                self._event("warning", "mavlink.io_error", f"{self.url}: {exc!r}; reopening")
                self._close()
        self._finish()

    def _service(self, conn: mavutil.mavfile) -> None:
        """One pass: wait for input or the next deadline, read what came, send what is due."""
        now = self._clock()
        next_due = min(self._next_heartbeat_s, self._last_command_out_s + RESEND_PERIOD_S,
                       self._link_deadline_s())
        timeout = min(max(next_due - now, 0.0), RESEND_PERIOD_S)
        readable, _, _ = select.select([conn.fd, self._wake_r], [], [], timeout)
        if self._wake_r in readable:
            try:
                while self._wake_r.recv(512):
                    pass
            except (BlockingIOError, InterruptedError):
                pass
        if conn.fd in readable:
            for _ in range(200):  # bounded, so a flood cannot starve the sends
                msg = conn.recv_msg()
                if msg is None:
                    break
                self._handle(msg, self._clock())
        now = self._clock()
        if now >= self._next_heartbeat_s:
            self._send(conn, [conn.mav.heartbeat_encode(
                mavlink2.MAV_TYPE_ONBOARD_CONTROLLER, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0,
                mavlink2.MAV_STATE_ACTIVE)], now)
            self.counts["heartbeats_out"] += 1
            self._next_heartbeat_s = max(self._next_heartbeat_s + HEARTBEAT_PERIOD_S, now)
        with self._lock:
            command, new = self._command, self._command_new
            self._command_new = False
        if command is not None and (new or now - self._last_command_out_s >= RESEND_PERIOD_S):
            self._send_command(conn, command, now)
        self._send(conn, self.ground_station.messages(conn.mav, int((now - self._started_s) * 1e3)), now)
        self._check_link(now)

    def _send_command(self, conn: mavutil.mavfile, command: tuple[float, float], now: float) -> None:
        time_usec = int((now - self._started_s) * 1e6)
        self._send(conn, command_messages(conn.mav, self.calibration, self._target, *command, time_usec),
                   now)
        self._last_command_out_s = now

    def _send(self, conn: mavutil.mavfile, messages: list[Any], now: float) -> None:
        for msg in messages:
            conn.mav.send(msg)
            self.counts["out"] += 1
            self._callback(self._on_message, "out", now, message_fields(msg))

    def _handle(self, msg: Any, t_s: float) -> None:
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            self.counts["bad_data"] += 1
            if t_s - self._last_bad_event_s >= BAD_DATA_EVENT_PERIOD_S:
                self._last_bad_event_s = t_s
                self._event("warning", "mavlink.bad_data",
                            f"{self.counts['bad_data']} bad packets so far, last: {msg.reason}")
            return
        self.counts["in"] += 1
        if mtype.startswith("UNKNOWN_"):
            self.counts["unknown"] += 1
        self._callback(self._on_message, "in", t_s, message_fields(msg))
        source = (msg.get_srcSystem(), msg.get_srcComponent())
        if mtype == "HEARTBEAT":
            self._heartbeat_in(msg, source, t_s)
        elif source[0] == self._target[0] and mtype in ("SERVO_OUTPUT_RAW", "ACTUATOR_OUTPUT_STATUS"):
            self._feedback_in(msg, t_s)

    def _heartbeat_in(self, msg: Any, source: tuple[int, int], t_s: float) -> None:
        if self._target_fixed:
            if source[0] != self._target[0]:
                return
        elif self._last_heartbeat_in_s is None:
            if not is_vehicle_heartbeat(msg) or source[0] == self.system_id:
                return
            self._target = source
        elif source != self._target:
            return
        self.counts["heartbeats_in"] += 1
        self._last_heartbeat_in_s = t_s
        if not self._link_up:
            self._link_up = True
            name = "mavlink.link_regained" if self._lost_reported else "mavlink.link_up"
            self._event("info", name, f"vehicle {source[0]}:{source[1]} heard on {self.url}")
            self._lost_reported = False

    def _feedback_in(self, msg: Any, t_s: float) -> None:
        rudder_pwm = feedback_pwm(msg, self.calibration.rudder.channel)
        throttle_pwm = feedback_pwm(msg, self.calibration.throttle.channel)
        if rudder_pwm is None or throttle_pwm is None:
            return
        state = ActuatorState(t_s=t_s, rudder_deg=self.calibration.pwm_to_rudder_deg(rudder_pwm),
                              propeller=self.calibration.pwm_to_propeller(throttle_pwm))
        with self._lock:
            self._state = state

    def _link_deadline_s(self) -> float:
        if self._lost_reported:
            return math.inf
        last = self._last_heartbeat_in_s if self._last_heartbeat_in_s is not None else self._started_s
        return last + self.link_timeout_s

    def _check_link(self, now: float) -> None:
        if self._lost_reported or now < self._link_deadline_s():
            return
        self._link_up = False
        self._lost_reported = True
        since = ("since start" if self._last_heartbeat_in_s is None
                 else f"for {now - self._last_heartbeat_in_s:.1f} s")
        self._event("warning", "mavlink.link_lost",
                    f"no vehicle heartbeat on {self.url} {since} (timeout {self.link_timeout_s} s)")

    def _finish(self) -> None:
        conn = self._conn
        if conn is not None:
            try:
                self._send_command(conn, (0.0, 0.0), self._clock())
            except Exception as exc:  # noqa: BLE001 - closing anyway
                self._event("error", "mavlink.stop_command_failed", f"{exc!r}")
        self._close()
        self._event("info", "mavlink.closed", f"{self.url} closed after midships/stop command")

    def _close(self) -> None:
        conn, self._conn = self._conn, None
        if conn is not None:
            try:
                conn.close()
            except Exception:  # noqa: BLE001 - a broken connection may fail to close
                pass

    def _wake(self) -> None:
        try:
            self._wake_w.send(b"\0")
        except OSError:
            pass  # buffer full (a wake-up is already pending) or closed at stop

    def _event(self, level: str, name: str, message: str) -> None:
        self._callback(self._on_event, level, name, message)

    def _callback(self, function: Callable[..., None], *args: Any) -> None:
        try:
            function(*args)
        except Exception:  # noqa: BLE001 - a logging fault must not kill the link
            self.counts["callback_errors"] += 1
