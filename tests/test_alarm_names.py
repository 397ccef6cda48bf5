"""One name per alarm, typed end to end (issue 20, part 2): the names in hil/base/alarm_names.py are
the link's, the matrix's, the ground station's and the log's; the link hands its alarms over as
values (hil/run/link_alarms.py); an observation is logged under the alarm's own name and replayed
from it, and an old log's ``observed.<alarm>`` events still replay; every action has its ground
station code, decoded by pymavlink as a ground station would."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

import drivers.mavlink_link as mavlink_link
import drivers.transport as transport
from drivers.backoff import backoff_delays
from drivers.calibration import ActuatorCalibration
from drivers.mavlink_gcs import reassemble
from drivers.mavlink_link import LinkAlarm, MavlinkActuatorLink, mavlink2
from hil.base.alarm_names import LINK_ALARMS, Action, Alarm
from hil.config.mission import load_mission
from hil.core.alarms import (
    ACTIONS,
    ALARMS,
    EXTERNAL_ALARMS,
    AlarmMatrix,
    FailsafeSettings,
    observation_event,
    observation_of,
)
from hil.log.json_message import encode_message
from hil.log.mcaplog import McapLog, iter_log, read_metadata
from hil.replay.gateway import (
    INPUT_TOPICS,
    Acknowledged,
    Observed,
    legacy_observation,
    load_recorded,
    logged_input,
    replay_gateway,
)
from hil.run.groundstation import MODE_CODES, GroundStationFeed
from hil.run.link_alarms import observe_link_alarms
from hil.run.lockstep import run_lockstep

DISARMED_CAUSE = "vehicle disarmed in MANUAL; commands are not applied"


# --- the names --------------------------------------------------------------------------------------

def test_every_alarm_name_is_one_kind_of_the_matrix_and_every_link_alarm_is_observed():
    assert set(ALARMS) == set(Alarm)
    assert all(kind.name is name for name, kind in ALARMS.items())
    assert set(mavlink_link.ALARMS) == set(LINK_ALARMS) <= set(EXTERNAL_ALARMS)
    assert ACTIONS == tuple(Action) and ACTIONS[0] == "normal" and ACTIONS[-1] == "stop"


def test_a_name_is_a_plain_string_in_text_and_in_the_log():
    assert f"alarm.{Alarm.ACTUATOR_DISARMED}" == "alarm.actuator.disarmed"
    assert (Alarm.ACTUATOR_DISARMED == "actuator.disarmed"
            and {"actuator.disarmed": 1}[Alarm.ACTUATOR_DISARMED])
    record = observation_event(1.5, Alarm.ACTUATOR_DISARMED, DISARMED_CAUSE)
    assert type(record.message["name"]) is str
    assert json.loads(encode_message(record.message)) == {
        "level": 1, "name": "actuator.disarmed", "message": DISARMED_CAUSE, "file": "", "line": 0,
        "observed": True}


# --- the link's alarms as values --------------------------------------------------------------------

def test_the_link_alarms_reach_the_matrix_as_values_under_their_one_name():
    matrix, t_s = AlarmMatrix(FailsafeSettings()), 0.0
    raised = {Alarm.ACTUATOR_DISARMED: LinkAlarm(DISARMED_CAUSE, 12.0),
              Alarm.ACTUATOR_SECOND_VEHICLE: LinkAlarm("another vehicle 2:1 on the link", 13.0)}
    observe_link_alarms(matrix.observe, raised)
    action, records = matrix.update(t_s)
    assert action == Action.STOP
    names = [r.message["name"] for r in records]
    assert names == ["actuator.disarmed", "actuator.second_vehicle", "alarm.actuator.disarmed",
                     "alarm.actuator.second_vehicle", "failsafe.stop"]
    assert records[2].message["message"] == f"vehicle disarmed: {DISARMED_CAUSE}"
    observe_link_alarms(matrix.observe, {})   # the link cleared them all
    action, records = matrix.update(0.1)
    assert action == Action.NORMAL
    assert [observation_of(r.message) for r in records[:2]] == [
        (Alarm.ACTUATOR_DISARMED, None), (Alarm.ACTUATOR_SECOND_VEHICLE, None)]
    assert "alarm.actuator.disarmed.cleared" in [r.message["name"] for r in records]


def test_a_link_never_started_holds_no_alarm_and_emits_no_alarm_event():
    events = []
    link = MavlinkActuatorLink("udpout:127.0.0.1:9", ActuatorCalibration(), lambda *a: None,
                               lambda *a: events.append(a))
    assert link.active_alarms() == {} and link.health().alarms == () and not link.alarm_raises
    link._raise_alarm(Alarm.ACTUATOR_WRONG_MODE, "vehicle in HOLD")   # as its heartbeat check does
    link._raise_alarm(Alarm.ACTUATOR_WRONG_MODE, "vehicle in LOITER")  # held: the first cause stays
    assert link.active_alarms()[Alarm.ACTUATOR_WRONG_MODE].cause == "vehicle in HOLD"
    assert link.health().alarms == (Alarm.ACTUATOR_WRONG_MODE,) and events == []
    link._clear_alarm(Alarm.ACTUATOR_WRONG_MODE)
    assert link.active_alarms() == {} and link.alarm_raises[Alarm.ACTUATOR_WRONG_MODE] == 1


def test_the_reconnect_back_off_is_one_function_of_the_drivers():
    assert transport.backoff_delays is mavlink_link.backoff_delays is backoff_delays
    delays = backoff_delays(mavlink_link.BACKOFF_MIN_S, mavlink_link.BACKOFF_MAX_S)
    assert [next(delays) for _ in range(6)] == [0.25, 0.5, 1.0, 2.0, 2.0, 2.0]


# --- the ground station -----------------------------------------------------------------------------

def test_every_action_has_its_own_ground_station_code_in_order():
    assert list(MODE_CODES) == list(Action)
    assert [MODE_CODES[action] for action in ACTIONS] == [0, 1, 2, 3, 4]


def ground_station_receives(link: MavlinkActuatorLink) -> list:
    """What the link queued for the ground station, as pymavlink decodes it off the wire."""
    sender = mavlink2.MAVLink(None, srcSystem=255, srcComponent=mavlink2.MAV_COMP_ID_ONBOARD_COMPUTER)
    wire = b"".join(m.pack(sender) for m in link.ground_station.messages(sender, 1_000))
    return mavlink2.MAVLink(None).parse_buffer(wire) or []


def test_the_ground_station_receives_the_stop_code_and_the_one_name_when_the_boat_stops():
    link = MavlinkActuatorLink("udpout:127.0.0.1:9", ActuatorCalibration(), lambda *a: None,
                               lambda *a: None)  # never started: what it queues is decoded
    feed, matrix = GroundStationFeed(link, period_s=0.1), AlarmMatrix(FailsafeSettings())
    for k, raised in enumerate(({}, {Alarm.ACTUATOR_DISARMED: LinkAlarm(DISARMED_CAUSE, 0.15)})):
        t_s = 0.2 * k   # two ticks inside every sensor timeout: the disarm is the only alarm
        observe_link_alarms(matrix.observe, raised)
        action, records = matrix.update(t_s)
        feed.events(records)
        feed.track(t_s, leg=0, cross_track_m=0.5, distance_to_waypoint_m=80.0, mode=action)
    messages = ground_station_receives(link)
    fs_mode = [m.value for m in messages if m.get_type() == "NAMED_VALUE_FLOAT" and m.name == "fs_mode"]
    assert fs_mode == [0.0, 4.0]     # normal, then stop: never -1
    statustexts = [m for m in messages if m.get_type() == "STATUSTEXT"]
    texts = reassemble([(m.id, m.chunk_seq, m.text.encode()) for m in statustexts])
    assert texts == [f"alarm.actuator.disarmed: vehicle disarmed: {DISARMED_CAUSE}",
                     f"failsafe.stop: normal -> stop: rudder midships, propeller stop "
                     f"(actuator.disarmed: {DISARMED_CAUSE})"]
    assert {m.severity for m in statustexts} == {mavlink2.MAV_SEVERITY_ERROR}


# --- observations in the log, and replay ------------------------------------------------------------

def test_logged_observations_read_back_and_foreign_or_damaged_events_are_skipped():
    appeared = observation_event(2.0, Alarm.LOG_WRITER, "log writer 2.5 s behind").message
    gone = observation_event(3.0, Alarm.LOG_WRITER, None).message
    assert logged_input(7, appeared) == Observed(7, Alarm.LOG_WRITER, "log writer 2.5 s behind")
    assert logged_input(8, gone) == Observed(8, Alarm.LOG_WRITER, None)
    assert logged_input(9, {"name": "failsafe.acknowledged", "message": "test acknowledged: x"}) \
        == Acknowledged(9, "test")
    for foreign in ({"name": "heading.missing", "message": "x", "observed": True},   # not external
                    {"name": "actuator.disarmed", "message": "x", "observed": "yes"},
                    {"name": "actuator.disarmed", "message": "x"}, {"name": 3}, {}):
        assert logged_input(1, foreign) is None


def test_an_old_logs_observed_events_are_read_as_before():
    assert legacy_observation("observed.actuator.disarmed", DISARMED_CAUSE) == (
        Alarm.ACTUATOR_DISARMED, DISARMED_CAUSE)
    assert legacy_observation("observed.actuator.disarmed.gone", "gone") == (Alarm.ACTUATOR_DISARMED, None)
    assert legacy_observation("observed.heading.missing", "x") is None
    assert logged_input(5, {"name": "observed.loop.overrun_streak", "message": "5 overruns"}) == \
        Observed(5, Alarm.LOOP_OVERRUN_STREAK, "5 overruns")


@pytest.fixture(scope="module")
def sailed(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("alarm-names") / "sailed.mcap"
    run_lockstep(load_mission(), path, duration_s=40.0)
    return path


def with_disarm(sailed: Path, out: Path, legacy: bool) -> tuple[Path, int, int]:
    """The sailed log's replay inputs with a disarm observed from tick 150 to tick 250, in the
    new form or the old one; the two ticks' log times."""
    recorded = load_recorded(sailed)
    raised_ns, cleared_ns = recorded.tick_ns[150], recorded.tick_ns[250]
    if legacy:
        added = [(raised_ns, {"name": "observed.actuator.disarmed", "message": DISARMED_CAUSE}),
                 (cleared_ns, {"name": "observed.actuator.disarmed.gone", "message": "gone"})]
    else:
        added = [(raised_ns, observation_event(0.0, Alarm.ACTUATOR_DISARMED, DISARMED_CAUSE).message),
                 (cleared_ns, observation_event(0.0, Alarm.ACTUATOR_DISARMED, None).message)]
    rows = [(t, topic, message) for topic, t, _, message in iter_log(sailed, INPUT_TOPICS + ("/events",))]
    rows += [(t, "/events", {"level": 1, "file": "", "line": 0, **message}) for t, message in added]
    rows.sort(key=lambda row: row[0])   # stable: an added event after the tick's own records
    with McapLog(out, read_metadata(sailed), epoch_ns=recorded.epoch_ns) as log:
        for t, topic, message in rows:
            log.write(topic, t, message)
    return out, raised_ns, cleared_ns


@pytest.mark.parametrize("legacy", [False, True], ids=["one name", "old log"])
def test_a_logged_disarm_replays_to_the_stop_at_its_ticks(sailed, tmp_path, legacy):
    log, raised_ns, cleared_ns = with_disarm(sailed, tmp_path / "disarmed.mcap", legacy)
    recorded = load_recorded(log)
    assert [(o.alarm, o.cause) for o in recorded.observations if isinstance(o, Observed)] == [
        (Alarm.ACTUATOR_DISARMED, DISARMED_CAUSE), (Alarm.ACTUATOR_DISARMED, None)]
    result = replay_gateway(recorded, tmp_path / "replayed.mcap")
    stopped = [command for t, command in zip(recorded.tick_ns, result.replayed_commands)
               if raised_ns <= t < cleared_ns]
    assert len(stopped) == 100 and all(propeller == 0.0 for _, propeller in stopped)
    assert result.replayed_commands[:150] == recorded.recorded_commands[:150]
    events = [(t, m["name"]) for _, t, _, m in iter_log(result.log_path, ["/events"])]
    assert (raised_ns, "alarm.actuator.disarmed") in events and (raised_ns, "failsafe.stop") in events
    assert (cleared_ns, "alarm.actuator.disarmed.cleared") in events
    assert not [name for _, name in events if name.startswith("observed.")]  # rewritten in one name


def test_the_old_and_the_new_form_replay_to_the_same_commands(sailed, tmp_path):
    new, _, _ = with_disarm(sailed, tmp_path / "new.mcap", legacy=False)
    old, _, _ = with_disarm(sailed, tmp_path / "old.mcap", legacy=True)
    assert (replay_gateway(load_recorded(new), tmp_path / "a.mcap").replayed_commands
            == replay_gateway(load_recorded(old), tmp_path / "b.mcap").replayed_commands)
