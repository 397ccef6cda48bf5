"""`hil log events` and the event counts of `hil log info` (issue 22 part 3), on a log written by
the gateway's own writer with the records the alarm matrix and the run write."""
from __future__ import annotations

import json

import pytest

from hil.base.alarm_names import Alarm
from hil.cli.main import main
from hil.core.alarms import observation_event
from hil.core.records import Record, event
from hil.log.events import read_events, select
from hil.log.loginfo import log_info
from hil.log.mcaplog import McapLog

RECORDS = [
    event(0.0, "info", "gateway.waiting", "waiting for a first position fix and heading"),
    event(1.0, "warning", "alarm.track.cross_track", "cross-track limit exceeded: 12.0 m"),
    event(3.5, "info", "alarm.track.cross_track.cleared", "cross-track limit exceeded cleared after 2.50 s"),
    observation_event(4.0, Alarm.ACTUATOR_DISARMED, "heartbeat says disarmed"),
    event(4.0, "error", "alarm.actuator.disarmed", "vehicle disarmed: heartbeat says disarmed"),
    observation_event(6.0, Alarm.ACTUATOR_DISARMED, None),
    event(6.0, "info", "alarm.actuator.disarmed.cleared", "vehicle disarmed cleared after 2.00 s"),
    event(7.0, "warning", "alarm.track.cross_track", "cross-track limit exceeded: 13.0 m"),
    event(8.0, "error", "alarm.heading.missing", "no heading: no THS for 2 s"),
]


@pytest.fixture()
def events_log(tmp_path):
    path = tmp_path / "events.mcap"
    with McapLog(path, {"mission": {"name": "test"}}, epoch_ns=1_700_000_000_000_000_000) as log:
        log.write_records(RECORDS)
        log.write_record(Record("/loop", 10.0, {"tick": 100, "latency_s": 0.0, "exec_s": 0.0,
                                                "overrun": False}))
    return path


def test_each_alarm_is_paired_with_its_clear_by_its_one_name(events_log):
    rows = read_events(events_log)
    assert [row.name for row in rows] == [r.message["name"] for r in RECORDS]
    held = {(row.t_s, row.name): (row.held_s, row.cleared) for row in rows if row.held_s is not None}
    assert held == {
        (1.0, "alarm.track.cross_track"): (2.5, True),
        (4.0, "actuator.disarmed"): (2.0, True),          # the observation, paired with its end
        (4.0, "alarm.actuator.disarmed"): (2.0, True),
        (7.0, "alarm.track.cross_track"): (3.0, False),   # raised again, held to the log's end
        (8.0, "alarm.heading.missing"): (2.0, False),
    }
    assert rows[3].level == "debug" and rows[4].level == "error"


def test_filters_by_level_and_name(events_log):
    rows = read_events(events_log)
    assert [r.name for r in select(rows, level="error")] == ["alarm.actuator.disarmed",
                                                             "alarm.heading.missing"]
    assert {r.name for r in select(rows, pattern="*cross_track*")} == {
        "alarm.track.cross_track", "alarm.track.cross_track.cleared"}


def test_cli_table_and_json(events_log, capsys):
    assert main(["log", "events", str(events_log), "--level", "warning"]) == 0
    text = capsys.readouterr().out.splitlines()
    assert text[0].split()[:4] == ["t", "s", "level", "name"]
    assert any("alarm.track.cross_track" in line and "2.5 s" in line for line in text)
    assert any("alarm.heading.missing" in line and "2.0 s (to the end)" in line for line in text)
    assert not any("gateway.waiting" in line for line in text)
    assert main(["log", "events", str(events_log), "--name", "alarm.heading.*", "--json"]) == 0
    (row,) = json.loads(capsys.readouterr().out)
    assert row == {"t_s": 8.0, "level": "error", "name": "alarm.heading.missing",
                   "message": "no heading: no THS for 2 s", "held_s": 2.0, "cleared": False}


def test_log_info_counts_the_events(events_log, capsys):
    counts = log_info(events_log).events
    assert counts == {"total": 9, "by_level": {"debug": 2, "info": 3, "warning": 2, "error": 2},
                      "alarms_raised": 4,
                      "alarms": {"track.cross_track": 2, "actuator.disarmed": 1, "heading.missing": 1}}
    assert main(["log", "info", str(events_log), "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert ("events: 9 (2 debug, 3 info, 2 warning, 2 error); alarms raised: 4 (track.cross_track x2, "
            "actuator.disarmed, heading.missing)") in out
