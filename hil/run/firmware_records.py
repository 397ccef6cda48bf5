"""The firmware's own navigation estimate as ``/firmware/estimate``, beside the gateway's ``/estimate``.

Usage (hil.run.sitl_lockstep: the firmware in the loop, MANUAL or AUTO)::

    firmware = FirmwareEstimates(mission.frame)
    FirmwareSession(..., on_message=firmware.observe)          # the link's thread: every message
    record = firmware.record(t_tick, last_tick_s, session.route_time_s)   # the tick's thread

``/firmware/estimate`` {x_m, y_m, psi_deg, u_m_s, v_m_s, r_deg_s}: the fields of ``/estimate``,
from the board's GLOBAL_POSITION_INT and ATTITUDE (drivers.mavlink_telemetry: north, east m from
the mission's origin, ψ deg clockwise from north, body velocities over ground). The gateway's
``/estimate`` stays its own filter's, so every controller is judged on the same estimate; this
topic shows what the firmware believes (its EKF on the same plant, from SITL's sensors).

One record at a tick when a message has updated the estimate since the last tick, stamped with
the route's time of the newest such message's arrival, kept within (last tick, this tick] as the
link's feedback is (hil.run.sitl_lockstep); nothing before the firmware has a position and an
attitude.
"""
from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

from drivers.mavlink_telemetry import FirmwareTelemetry
from hil.base.frames import LocalFrame
from hil.core.records import Record, quantize_s
from hil.run.arrivals import after

TOPIC = "/firmware/estimate"


class FirmwareEstimates:
    """The firmware's estimate from the link's messages, a record per tick (module docstring)."""

    def __init__(self, frame: LocalFrame) -> None:
        self._telemetry = FirmwareTelemetry(frame)
        self._lock = threading.Lock()
        self._updated_s: float | None = None   # SITL's clock at the newest update not yet logged

    def observe(self, direction: str, t_s: float, fields: dict[str, Any]) -> None:
        """One message of the link (``on_message``: direction, SITL time s, its fields)."""
        if direction != "in":
            return
        with self._lock:
            if self._telemetry.observe(fields):
                self._updated_s = t_s

    def record(self, t_tick: float, last_tick_s: float,
               route_time_s: Callable[[float], float]) -> Record | None:
        """The tick's /firmware/estimate (run time t_tick s; the last tick's last_tick_s s;
        route_time_s: SITL's clock to the route's), or None without a new estimate."""
        with self._lock:
            updated_s, estimate = self._updated_s, self._telemetry.estimate()
            if estimate is not None:
                self._updated_s = None
        if updated_s is None or estimate is None:
            return None
        t_s = min(max(quantize_s(route_time_s(updated_s)), after(last_tick_s)), t_tick)
        return Record(TOPIC, t_s, {"x_m": estimate.north_m, "y_m": estimate.east_m,
                                   "psi_deg": estimate.psi_deg, "u_m_s": estimate.u_m_s,
                                   "v_m_s": estimate.v_m_s, "r_deg_s": estimate.r_deg_s})
