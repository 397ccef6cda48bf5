"""What a ground station connected to the autopilot sees of a real-time run, over the actuator link.

- **Alarms**: every /events record that raises or clears an alarm goes out as a STATUSTEXT (severity
  from its level, long texts chunked: drivers/mavlink_gcs.py), text ``"<name>: <message>"``. An
  alarm event is one of level warning or above (every raise: the step's ``alarm.position.no_fix``,
  ``failsafe.hold_heading``, the run's ``failsafe.transport_lost``, the drivers' ``mavlink.link_lost``
  ...) or one in an alarm namespace (:data:`ALARM_NAMESPACES`: ``alarm.``, ``failsafe.``) at any
  level, which takes in the clears (``alarm.<name>.cleared``, ``failsafe.normal``,
  ``failsafe.transport_reopened``, ...). The rule reads the records, not who wrote them, so any
  alarm source that logs to /events is covered. An observation's record (level debug, named by
  its alarm, hil.core.alarms.observation_event) is not one: the alarm it raises goes out.
- **Track state**, every :data:`TRACK_PERIOD_S` = 1 s (the first tick at or after each whole
  second of a grid started by the first tick), one NAMED_VALUE_FLOAT each:

  ===========  =====================================================================
  name         value
  ===========  =====================================================================
  xtrack_m     cross-track error (m, + to starboard of the leg)
  wp_dist_m    distance to the waypoint the leg ends at (m)
  leg          leg sailed, from 1 (as the status line shows it); 0 before guidance
  fs_mode      the failsafe action (:data:`MODE_CODES`): 0 normal, 1 dead reckoning,
               2 holding heading, 3 midships (no heading), 4 stop
  ===========  =====================================================================

  (cross-track and distance are left out while guidance has no estimate to work from).

  Alarms go out under the one name they have everywhere (hil.base.alarm_names), e.g.
  ``alarm.actuator.disarmed: vehicle disarmed: vehicle disarmed in MANUAL; ...``.

Everything is only queued here (the link's I/O thread sends), so the loop's thread does no I/O.
"""
from __future__ import annotations

from collections.abc import Iterable

from drivers.mavlink_link import MavlinkActuatorLink
from hil.base.alarm_names import Action
from hil.core.alarms import EVENT_NAMESPACES
from hil.core.records import LOG_LEVEL, Record

TRACK_PERIOD_S = 1.0
ALARM_NAMESPACES = EVENT_NAMESPACES
"""Alarm events at any level (hil.core.alarms): the matrix's and, in ``failsafe.``, the run's device
alarms (hil.run.boat), so their clears, logged at info, go out too."""
ALARM_MIN_LEVEL = LOG_LEVEL["warning"]
MODE_CODES = {Action.NORMAL: 0, Action.DEAD_RECKONING: 1, Action.HOLD_HEADING: 2, Action.MIDSHIPS: 3,
              Action.STOP: 4}
"""fs_mode value of every action, in their order least to most conservative (a test checks that
every action has one: stop was once missing, and the ground station got no code as the boat
stopped)."""
LEVEL_NAMES = {number: name for name, number in LOG_LEVEL.items()}


def is_alarm_event(record: Record) -> bool:
    """True for an /events record that raises or clears an alarm (rule in the module docstring)."""
    if record.topic != "/events":
        return False
    return (record.message.get("level", 0) >= ALARM_MIN_LEVEL
            or str(record.message.get("name", "")).startswith(ALARM_NAMESPACES))


def statustext_of(record: Record) -> tuple[str, str]:
    """(level name, text) of an alarm event for send_statustext."""
    level = LEVEL_NAMES.get(record.message.get("level"), "info")
    return level, f"{record.message.get('name', '')}: {record.message.get('message', '')}"


class GroundStationFeed:
    """Alarms and track state of a run to the ground station, through the actuator link."""

    def __init__(self, link: MavlinkActuatorLink, period_s: float = TRACK_PERIOD_S) -> None:
        self._link = link
        self._period_s = period_s
        self._next_track_s: float | None = None
        self.texts_sent = 0

    def events(self, records: Iterable[Record]) -> None:
        """Forward the alarm events among records (any thread)."""
        for record in records:
            if is_alarm_event(record):
                self._link.send_statustext(*statustext_of(record))
                self.texts_sent += 1

    def track(self, t_s: float, leg: int | None, cross_track_m: float | None,
              distance_to_waypoint_m: float | None, mode: Action) -> None:
        """Queue the track state if a period has passed since the last (the loop's thread, each tick)."""
        if self._next_track_s is not None and t_s < self._next_track_s:
            return
        # on a fixed 1 s grid (so ticks of 0.1 s give exactly 1 Hz), restarted after a stall
        grid = (self._next_track_s if self._next_track_s is not None else t_s) + self._period_s
        self._next_track_s = grid if grid > t_s else t_s + self._period_s
        values = {"leg": 0.0 if leg is None else float(leg + 1), "fs_mode": float(MODE_CODES[mode])}
        if cross_track_m is not None:
            values["xtrack_m"] = cross_track_m
        if distance_to_waypoint_m is not None:
            values["wp_dist_m"] = distance_to_waypoint_m
        self._link.send_named_values(values)
