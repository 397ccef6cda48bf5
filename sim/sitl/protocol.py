"""ArduPilot SITL's JSON physics backend, on the wire (``ardurover --model JSON:127.0.0.1``).

Usage::

    packet = parse_servo_packet(datagram)              # 40 bytes from SITL
    state = sitl_state(t_s, north_m, east_m, psi_rad, u, v, r, du_dt, dv_dt)
    sock.sendto(state_reply(state), sender)

Written from the protocol as ArduPilot's ``libraries/SITL/SIM_JSON.cpp`` implements it:

- **Servo packet** (SITL → physics, UDP port 9002 + 10·instance): ``<HHI16H``, 40 bytes: magic 18458,
  frame_rate (Hz, SITL's SIM_RATE_HZ), frame_count (advances by one after each reply SITL parsed),
  16 PWM values (µs) of the servo outputs SERVO1..16.
- **State reply** (physics → the sender's address): one JSON object on one line framed as
  ``"\\n{...}\\n"``. SITL finds each key with ``strstr`` and reads the value right after ``"key":``
  with ``strtod``/``sscanf("[%lf, %lf, %lf]")``, so the separators must be compact (no space after
  the colon) and every number finite. Required: ``timestamp`` (s, SITL's clock advances by its
  difference), ``imu.gyro`` [p, q, r] rad/s and ``imu.accel_body`` [x, y, z] m/s² (the accelerometer's
  specific force, z = −g at rest), ``position`` [N, E, D] m from home, ``velocity`` [vN, vE, vD] m/s;
  and ``attitude`` [roll, pitch, yaw] rad (or ``quaternion``).

Frames, written once here. The project's local frame is x north, y east, ψ clockwise from north
(hil/base/frames.py), body x forward, y starboard, r positive turning to starboard; SITL's are NED
and body FRD (forward, right, down). So for the plant's 3-DOF state (no roll, pitch or heave):

    position  = [x_north, y_east, 0]             attitude = [0, 0, ψ]        (NED yaw = ψ)
    velocity  = [u cos ψ − v sin ψ, u sin ψ + v cos ψ, 0]                    (η̇ = R(ψ) ν)
    gyro      = [0, 0, r]
    accel     = [u̇ − r v, v̇ + r u, −g]            (ν̇ + ω × ν, minus gravity [0, 0, g] in FRD)

u, v are the body velocities over ground, u̇, v̇ their time derivatives (the plant's state derivative);
g = 9.80665 m/s².

Geodesy: SITL turns the NED position into latitude and longitude with ArduPilot's spherical scaling
(Location::offset: 111 318.845 m per degree of latitude, longitude scaled by the cosine of the
mid-latitude), the project with the WGS-84 radii of LocalFrame (hil/base/frames.py); at 53.6° N they
differ by 0.02 % north and 0.22 % east (2.3 m at 1 km east, measured). ``ardupilot_position_m``
gives the offsets SITL must be told so that the latitude and longitude it reports are LocalFrame's
for the plant's position:

    north' = (φ − φ0) · M,   east' = (λ − λ0) · M · cos((φ + φ0)/2),   M = 111 318.845 m/deg

with (φ, λ) = LocalFrame.to_geodetic(x_north, y_east). Velocity and accelerations stay in true
metres (the 0.2 % between them and the warped position is far below the EKF's noise).
"""
from __future__ import annotations

import json
import math
import struct
from dataclasses import dataclass

from hil.base.frames import LocalFrame, wrap_deg, wrap_rad

SERVO_MAGIC = 18458
SERVO_PACKET = struct.Struct("<HHI16H")
"""magic, frame_rate (Hz), frame_count, 16 PWM (µs): 40 bytes."""
SERVO_CHANNELS = 16
JSON_BASE_PORT = 9002
"""UDP port SITL sends its servo packets to, + 10 per instance (-I N)."""
MAVLINK_BASE_PORT = 5760
"""SITL's serial0 (MAVLink, TCP), + 10 per instance."""
PORTS_PER_INSTANCE = 10
GRAVITY_M_S2 = 9.80665
ARDUPILOT_M_PER_DEG = 111318.84502145034
"""ArduPilot's metres per degree of latitude (LOCATION_SCALING_FACTOR × 1e7)."""


class PacketError(ValueError):
    """A datagram that is not SITL's 16-channel servo packet."""


@dataclass(frozen=True, slots=True)
class ServoPacket:
    """One servo packet: SITL's frame rate (Hz), its frame count, 16 PWM values (µs, SERVO1 first)."""
    frame_rate_hz: int
    frame_count: int
    pwm_us: tuple[int, ...]

    def pwm_of(self, servo: int) -> int:
        """PWM (µs) of 1-based servo output ``servo``."""
        return self.pwm_us[servo - 1]


def parse_servo_packet(datagram: bytes) -> ServoPacket:
    """The servo packet in a datagram; PacketError for a wrong size, magic or zero frame rate."""
    if len(datagram) != SERVO_PACKET.size:
        raise PacketError(f"servo packet of {len(datagram)} bytes, expected {SERVO_PACKET.size}"
                          " (a 32-channel build is not supported)")
    magic, frame_rate, frame_count, *pwm = SERVO_PACKET.unpack(datagram)
    if magic != SERVO_MAGIC:
        raise PacketError(f"servo packet magic {magic}, expected {SERVO_MAGIC}")
    if frame_rate == 0:
        raise PacketError("servo packet with frame rate 0")
    return ServoPacket(frame_rate, frame_count, tuple(pwm))


def servo_packet(frame_rate_hz: int, frame_count: int, pwm_us: tuple[int, ...] | list[int]) -> bytes:
    """The 40-byte packet SITL would send (for tests and for a stand-in of SITL)."""
    pwm = list(pwm_us) + [0] * (SERVO_CHANNELS - len(pwm_us))
    return SERVO_PACKET.pack(SERVO_MAGIC, frame_rate_hz, frame_count, *pwm[:SERVO_CHANNELS])


@dataclass(frozen=True, slots=True)
class SitlState:
    """What the JSON reply carries, in SITL's frames (module docstring): timestamp (s), gyro
    [p, q, r] (rad/s, FRD), accel_body [x, y, z] (m/s², specific force, FRD), position [N, E, D] (m
    from home), attitude [roll, pitch, yaw] (rad), velocity [vN, vE, vD] (m/s)."""
    timestamp_s: float
    gyro_rad_s: tuple[float, float, float]
    accel_body_m_s2: tuple[float, float, float]
    position_ned_m: tuple[float, float, float]
    attitude_rad: tuple[float, float, float]
    velocity_ned_m_s: tuple[float, float, float]


def sitl_state(t_s: float, north_m: float, east_m: float, psi_rad: float, u_m_s: float, v_m_s: float,
               r_rad_s: float, du_dt_m_s2: float, dv_dt_m_s2: float) -> SitlState:
    """The plant's 3-DOF state (project frame) as SITL's state (NED, FRD): the equations of the module
    docstring. ψ (rad, clockwise from north) is NED yaw as it is, wrapped to (−π, π]."""
    c, s = math.cos(psi_rad), math.sin(psi_rad)
    return SitlState(
        timestamp_s=t_s,
        gyro_rad_s=(0.0, 0.0, r_rad_s),
        accel_body_m_s2=(du_dt_m_s2 - r_rad_s * v_m_s, dv_dt_m_s2 + r_rad_s * u_m_s, -GRAVITY_M_S2),
        position_ned_m=(north_m, east_m, 0.0),
        attitude_rad=(0.0, 0.0, wrap_rad(psi_rad)),
        velocity_ned_m_s=(c * u_m_s - s * v_m_s, s * u_m_s + c * v_m_s, 0.0))


def state_reply(state: SitlState) -> bytes:
    """The reply datagram: ``"\\n{...}\\n"``, compact JSON (SITL reads each value right after
    ``"key":``). ValueError if a number is not finite (SITL would read garbage)."""
    body = {"timestamp": state.timestamp_s,
            "imu": {"gyro": list(state.gyro_rad_s), "accel_body": list(state.accel_body_m_s2)},
            "position": list(state.position_ned_m),
            "attitude": list(state.attitude_rad),
            "velocity": list(state.velocity_ned_m_s)}
    text = json.dumps(body, separators=(",", ":"), allow_nan=False)
    return b"\n" + text.encode("ascii") + b"\n"


def instance_ports(instance: int) -> tuple[int, int]:
    """(MAVLink serial0 TCP port, JSON servo UDP port) of SITL instance N (``-I N``: +10·N each)."""
    if not 0 <= instance <= 200:
        raise ValueError(f"SITL instance {instance} is not in 0..200")
    shift = PORTS_PER_INSTANCE * instance
    return MAVLINK_BASE_PORT + shift, JSON_BASE_PORT + shift


def ardupilot_position_m(frame: LocalFrame, north_m: float, east_m: float) -> tuple[float, float]:
    """(north', east') m from home to tell SITL for the plant's (north_m, east_m) in ``frame``, so
    that SITL's latitude and longitude are LocalFrame's (module docstring, Geodesy). SITL's home must
    be the frame's origin."""
    lat_deg, lon_deg = frame.to_geodetic(north_m, east_m)
    mid_lat_rad = math.radians(0.5 * (lat_deg + frame.origin_lat_deg))
    return ((lat_deg - frame.origin_lat_deg) * ARDUPILOT_M_PER_DEG,
            wrap_deg(lon_deg - frame.origin_lon_deg) * ARDUPILOT_M_PER_DEG * math.cos(mid_lat_rad))
