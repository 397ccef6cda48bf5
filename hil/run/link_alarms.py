"""The actuator link's alarms handed to the step as observations: values, not event strings.

The link (drivers/mavlink_link.py) holds each of its raised alarms (``LINK_ALARMS`` of
hil.base.alarm_names) by its one name, as a ``LinkAlarm`` (cause, time raised). Once a tick, before the step,
:func:`observe_link_alarms` hands every one of the link's alarms to the step's alarm matrix
(``Gateway.observe``): the cause while the link holds it, None while it does not. The matrix
raises and clears them at that tick under the same names (``/events`` ``alarm.actuator.disarmed``
...) and logs each observation for replay (hil.core.alarms.observation_event); what each calls for
is hil/core/alarms.py's (``actuator.link_lost``, ``disarmed`` and ``wrong_mode`` stop; the others
are alarms only).
"""
from __future__ import annotations

from collections.abc import Callable, Mapping

from drivers.mavlink_link import LinkAlarm
from hil.base.alarm_names import LINK_ALARMS, Alarm

Observe = Callable[[Alarm, "str | None"], None]
"""Where an observation goes: hil.core.step.Gateway.observe (alarm, cause; None when gone)."""


def observe_link_alarms(observe: Observe, raised: Mapping[Alarm, LinkAlarm]) -> None:
    """Hand each of the link's alarms to observe: its cause when raised (the link's
    ``active_alarms()``), else None (not, or no longer, raised)."""
    for alarm in LINK_ALARMS:
        link_alarm = raised.get(alarm)
        observe(alarm, None if link_alarm is None else link_alarm.cause)
