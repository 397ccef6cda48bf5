"""The one name of every alarm and of every action, from the actuator link to the report.

An alarm is named once, here: the actuator link (drivers/mavlink_link.py) holds its alarms by these
names, the alarm matrix (hil/core/alarms.py) raises them by them (``/events`` ``alarm.<name>``,
``alarm.<name>.cleared``), and the status line, the ground station's STATUSTEXT and the run report
show them as they are. They live in hil/base, the lowest room, because the drivers below the core
need them too.

Both are :class:`enum.StrEnum`: a member *is* its name as a string (``Alarm.ACTUATOR_DISARMED ==
"actuator.disarmed"``, the same hash, and an f-string or JSON gives the name), so logs and events
stay plain strings, while code names an alarm by a constant a typo cannot miss.
"""
from __future__ import annotations

from enum import StrEnum


class Action(StrEnum):
    """What the gateway does, least to most conservative (each includes what the ones before do);
    hil/core/alarms.py says which alarm calls for which."""
    NORMAL = "normal"
    DEAD_RECKONING = "dead_reckoning"
    HOLD_HEADING = "hold_heading"
    MIDSHIPS = "midships"
    STOP = "stop"


class Alarm(StrEnum):
    """Every alarm the gateway raises, by its one name ``<subject>.<condition>``."""
    POSITION_NO_FIX = "position.no_fix"
    POSITION_DEGRADED = "position.degraded"
    POSITION_REFUSED = "position.refused"
    HEADING_MISSING = "heading.missing"
    HEADING_FROZEN = "heading.frozen"
    HEADING_INVALID = "heading.invalid"
    ACTUATOR_LINK_LOST = "actuator.link_lost"
    ACTUATOR_NOT_FOLLOWING = "actuator.not_following"
    ACTUATOR_DISARMED = "actuator.disarmed"
    ACTUATOR_WRONG_MODE = "actuator.wrong_mode"
    ACTUATOR_COMMAND_REFUSED = "actuator.command_refused"
    ACTUATOR_SECOND_VEHICLE = "actuator.second_vehicle"
    ACTUATOR_FEEDBACK_MISSING = "actuator.feedback_missing"
    ACTUATOR_FEEDBACK_STALE = "actuator.feedback_stale"
    TRACK_CROSS_TRACK = "track.cross_track"
    TRACK_COURSE_DIFFERENCE = "track.course_difference"
    LOOP_OVERRUN_STREAK = "loop.overrun_streak"
    LOG_WRITER = "log.writer"
    LOG_FAILED = "log.failed"
    DISK_NEARLY_FULL = "disk.nearly_full"


LINK_ALARMS = (Alarm.ACTUATOR_LINK_LOST, Alarm.ACTUATOR_FEEDBACK_MISSING,
               Alarm.ACTUATOR_FEEDBACK_STALE, Alarm.ACTUATOR_DISARMED, Alarm.ACTUATOR_WRONG_MODE,
               Alarm.ACTUATOR_COMMAND_REFUSED, Alarm.ACTUATOR_SECOND_VEHICLE)
"""The alarms the actuator link itself observes (drivers/mavlink_link.py), which the run hands to
the alarm matrix (hil/run/link_alarms.py)."""
