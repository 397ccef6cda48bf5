"""Reading a run's alarms back from its MCAP log (the mcap library), and the checks of one episode in
which the vehicle refused the gateway's commands (tests/test_actuator_alarms.py, test_sitl_alarms.py)."""
from __future__ import annotations

import json
from pathlib import Path

from mcap.reader import make_reader

TRIM_US = 1500            # the boards' RC trim in these tests: rudder midships, propeller stop
RUDDER_SETTLED_S = 3.1    # 35 deg back to midships at the steering gear's 11.4 deg/s


def read_log(path: Path) -> dict[str, list[tuple[int, dict]]]:
    """{topic: [(log_time_ns, message), ...]} in log-time order."""
    topics: dict[str, list[tuple[int, dict]]] = {}
    with open(path, "rb") as stream:
        for _schema, channel, message in make_reader(stream).iter_messages(log_time_order=True):
            topics.setdefault(channel.topic, []).append((message.log_time, json.loads(message.data)))
    return topics


def first(events: list[tuple[int, dict]], name: str, after_ns: int = 0) -> int:
    """The log time (ns) of the first event of this name at or after after_ns."""
    times = [t for t, m in events if m["name"] == name and t >= after_ns]
    assert times, f"no {name} after {after_ns}: {[m['name'] for _, m in events]}"
    return times[0]


def observed(events: list[tuple[int, dict]], name: str, present: bool, after_ns: int = 0) -> int:
    """The log time (ns) of the first observation of the alarm name appearing (present) or going,
    at or after after_ns: an /events record under the alarm's name with its field ``observed``."""
    times = [t for t, m in events
             if m["name"] == name and m.get("observed") is present and t >= after_ns]
    assert times, f"no observation of {name} {'appearing' if present else 'going'} after {after_ns}"
    return times[0]


def alarm_events(events: list[tuple[int, dict]]) -> list[tuple[int, str, bool | None]]:
    """(log time, name, observed) of every alarm, action and observation event (observed: None
    for the first two)."""
    return [(t, m["name"], m.get("observed")) for t, m in events
            if m["name"].startswith(("alarm.", "failsafe.")) or "observed" in m]


def check_stop_episode(topics: dict, name: str, start_ns: int = 0,
                       acknowledge: bool = False) -> tuple[int, int, int]:
    """The link's alarm name observed after start_ns must raise the matrix's alarm of that name and
    stop at the same tick (propeller 0 at once, the rudder command back to midships at the gear's
    rate, both RC overrides at trim on the wire), clear when the link's clears (held for the operator
    when acknowledge) and resume track control. Returns (raised, cleared, resumed), ns."""
    events = topics["/events"]
    raised = first(events, f"alarm.{name}", start_ns)
    assert observed(events, name, True, start_ns) == raised         # the tick it was observed
    assert first(events, "failsafe.stop", start_ns) == raised        # the same tick
    cleared = first(events, f"alarm.{name}.cleared", raised)
    assert observed(events, name, False, raised) == cleared
    resumed = first(events, "failsafe.normal", cleared)
    if acknowledge:
        acknowledged = first(events, "failsafe.acknowledged", cleared)
        assert first(events, "failsafe.awaiting_ack", cleared) == cleared < acknowledged <= resumed
    else:
        assert resumed == cleared

    control = topics["/control"]
    assert [m for t, m in control if t < raised][-1]["propeller_cmd"] > 0.0  # it was sailing
    stopped = [m for t, m in control if raised <= t < resumed]
    assert stopped and all(m["propeller_cmd"] == 0.0 for m in stopped)      # propeller stop at once
    settled = [m for t, m in control if raised + RUDDER_SETTLED_S * 1e9 <= t < resumed]
    assert settled and all(m["rudder_cmd_deg"] == 0.0 for m in settled)
    rudder = [abs(m["rudder_cmd_deg"]) for m in stopped]
    assert all(b <= a + 1e-9 for a, b in zip(rudder, rudder[1:]))         # never a step away
    # on the wire: the RC overrides sent once settled are both at trim (midships, stop)
    overrides = [m for t, m in topics["/mavlink/out"]
                 if m["mavpackettype"] == "RC_CHANNELS_OVERRIDE"
                 and raised + (RUDDER_SETTLED_S + 0.4) * 1e9 <= t < resumed]
    assert overrides and all(m["chan1_raw"] == TRIM_US and m["chan3_raw"] == TRIM_US
                             for m in overrides)
    return raised, cleared, resumed
