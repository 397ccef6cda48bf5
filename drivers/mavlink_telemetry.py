"""What an ArduPilot Rover board says its navigation estimates, in the project's frame and units (pure).

Usage::

    telemetry = FirmwareTelemetry(mission.frame)
    telemetry.observe(fields)       # every message of the board as the link logs it (others ignored)
    telemetry.estimate()            # FirmwareEstimate | None: its EKF's state

``fields`` is a message as drivers.mavlink_link hands every message in to its ``on_message``
(``message_fields``: pymavlink's ``to_dict()``, ``mavpackettype`` naming it, NaN as None). From
the messages Rover streams to a ground station (request them with MAV_CMD_SET_MESSAGE_INTERVAL
where it does not):

- **GLOBAL_POSITION_INT** (lat, lon ×1e7 deg; vx, vy cm/s north, east over ground): the position
  through ``LocalFrame.to_local`` (north, east m from the mission's origin; with the SITL physics's
  geodesy the board's latitude and longitude are LocalFrame's, sim.sitl.protocol), and the velocity
  over ground rotated into the body by ψ: u = vN cos ψ + vE sin ψ, v = −vN sin ψ + vE cos ψ (m/s;
  body x forward, y starboard, hil/base/frames.py). Latitude and longitude both 0: no fix yet;
- **ATTITUDE** (yaw rad, NED: clockwise from north; yawspeed rad/s about body down, positive
  turning to starboard): ψ deg wrapped to (−180, 180], r deg/s. NED's yaw is the project's ψ as it
  is, and a yaw rate about down is the project's r as it is.

``estimate()`` is None until a position and an attitude have both come. It carries
``time_boot_ms`` of the newer of the two (the board's clock, ms), for whoever wants its age.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from hil.base.frames import LocalFrame, ground_to_body_m_s, wrap_deg

POSITION_FIELDS = ("lat", "lon", "vx", "vy", "time_boot_ms")
ATTITUDE_FIELDS = ("yaw", "yawspeed", "time_boot_ms")


@dataclass(frozen=True, slots=True)
class FirmwareEstimate:
    """The board's state in the project's frame: north, east (m from the mission's origin), ψ (deg
    clockwise from north), u, v (m/s body, over ground), r (deg/s, + to starboard); ``time_boot_ms``
    of the newer of the two messages it comes from."""
    north_m: float
    east_m: float
    psi_deg: float
    u_m_s: float
    v_m_s: float
    r_deg_s: float
    time_boot_ms: int


def _complete(fields: dict[str, Any], names: tuple[str, ...]) -> bool:
    """Every named field present and a number (a NaN arrives as None)."""
    return all(isinstance(fields.get(name), (int, float)) for name in names)


class FirmwareTelemetry:
    """The newest estimate of one board, from its messages (module docstring)."""

    def __init__(self, frame: LocalFrame) -> None:
        self.frame = frame
        self._position: dict[str, Any] | None = None
        self._attitude: dict[str, Any] | None = None

    def observe(self, fields: dict[str, Any]) -> bool:
        """Take one message's fields; True if it changed the estimate (GLOBAL_POSITION_INT with a
        fix, ATTITUDE), False for any other."""
        kind = fields.get("mavpackettype")
        if kind == "GLOBAL_POSITION_INT" and _complete(fields, POSITION_FIELDS) \
                and (fields["lat"] != 0 or fields["lon"] != 0):
            self._position = fields
        elif kind == "ATTITUDE" and _complete(fields, ATTITUDE_FIELDS):
            self._attitude = fields
        else:
            return False
        return True

    def estimate(self) -> FirmwareEstimate | None:
        """The board's state now (module docstring), or None before a position and an attitude."""
        position, attitude = self._position, self._attitude
        if position is None or attitude is None:
            return None
        north_m, east_m = self.frame.to_local(position["lat"] / 1e7, position["lon"] / 1e7)
        psi_rad = attitude["yaw"]
        u_m_s, v_m_s = ground_to_body_m_s(psi_rad, position["vx"] / 100.0, position["vy"] / 100.0)
        return FirmwareEstimate(north_m, east_m, wrap_deg(math.degrees(psi_rad)), u_m_s, v_m_s,
                                math.degrees(attitude["yawspeed"]),
                                max(position["time_boot_ms"], attitude["time_boot_ms"]))
