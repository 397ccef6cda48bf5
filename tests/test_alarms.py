"""The alarm matrix (hil/core/alarms.py): fed samples by hand with the gates' verdicts on them (the
real hil.core.plausibility gate, as the step does), each alarm raised and cleared by its own
condition, several at once, the most conservative action, acknowledgement, the inputs from outside
the core, and the [failsafe] settings' checks."""
from __future__ import annotations

import dataclasses

import pytest

from hil.base.frames import LocalFrame
from hil.base.samples import Heading, PositionFix, RateOfTurn
from hil.config.mission import load_mission
from hil.config.strict_toml import ConfigError
from hil.core.alarms import (
    ALARMS,
    DEAD_RECKONING,
    HOLD_HEADING,
    MIDSHIPS,
    NORMAL,
    STOP,
    AlarmMatrix,
    FailsafeSettings,
    NotClosing,
    acknowledged_by,
    bounded_rudder,
    observation_of,
)
from hil.core.plausibility import Plausibility, PlausibilitySettings
from hil.core.verdict import Reason, Verdict

DT = 0.1
FRAME = LocalFrame(53.596, 19.563)
ROUTE = ((0.0, 0.0), (400.0, 0.0))


class Feed:
    """Healthy sensors at their rates (DGPS 2 Hz, gyro 10 Hz, feedback every tick) unless told not to."""

    def __init__(self, settings: FailsafeSettings = FailsafeSettings()) -> None:
        self.matrix = AlarmMatrix(settings)
        self.gate = Plausibility(PlausibilitySettings(), FRAME, ROUTE, settings)
        self.t = 0.0
        self.k = 0
        self.events: list[tuple[float, str]] = []
        self.fix_quality: int | None = 2
        self.heading: float | None = 10.0
        self.rudder: float | None = 0.0
        self.heading_step = 0.05

    def tick(self, n: int = 1) -> str:
        for _ in range(n):
            self.k += 1
            self.t = round(self.k * DT, 9)
            if self.fix_quality is not None and self.k % 5 == 0:
                self.fix(self.fix_quality)
            if self.heading is not None:
                self.heading += self.heading_step
                self.judged_heading(round(self.heading, 2), "A")
            if self.rudder is not None:
                self.matrix.actuator_feedback(self.t, self.rudder)
            self.matrix.command(0.0)
            action, records = self.matrix.update(self.t)
            self.events += [(r.t_s, r.message["name"]) for r in records]
            self.last_records = records
        return action

    def names(self) -> list[str]:
        return [name for _, name in self.events]

    def fix(self, quality: int) -> None:
        lat_deg, lon_deg = FRAME.to_geodetic(0.0, 0.0)
        fix = PositionFix(self.t, lat_deg, lon_deg, quality, 9, 0.9, None)
        self.matrix.fix(self.t, quality, self.gate.judge(fix, None, []))

    def judged_heading(self, heading_deg: float, mode: str) -> None:
        self.matrix.heading(self.t, self.gate.judge(Heading(self.t, heading_deg, mode), None, []))

    def rate_of_turn(self, rate_deg_s: float) -> None:
        assert self.gate.judge(RateOfTurn(self.t, rate_deg_s), None, []).usable


def test_healthy_sensors_raise_nothing():
    feed = Feed()
    assert feed.tick(300) == NORMAL
    assert feed.events == []


def test_each_alarm_has_an_action_or_is_an_alarm_only():
    assert {kind.action for kind in ALARMS.values()} == {None, DEAD_RECKONING, MIDSHIPS, STOP}
    assert len(ALARMS) == 20


def test_heading_loss_within_the_timeout_and_position_loss_at_once_both_raised_worse_wins():
    feed = Feed()
    feed.tick(20)
    feed.heading = None
    feed.fix_quality = None
    last_heading = feed.t
    assert feed.tick(4) == MIDSHIPS
    raised = dict((name, t) for t, name in feed.events)
    assert raised["alarm.heading.missing"] - last_heading <= 0.4 + 1e-9
    feed.tick(20)
    assert "alarm.position.no_fix" in raised or "alarm.position.no_fix" in feed.names()
    assert feed.matrix.names == ("heading.missing", "position.no_fix")
    feed.heading = 10.0
    assert feed.tick(1) == DEAD_RECKONING  # heading back, position still lost
    feed.fix_quality = 2
    assert feed.tick(10) == NORMAL
    assert feed.names()[-1] == "failsafe.normal"


def test_dead_reckoning_turns_into_heading_hold_after_its_limit():
    settings = FailsafeSettings(dead_reckoning_max_s=5.0)
    feed = Feed(settings)
    feed.tick(10)
    feed.fix_quality = None
    actions = [feed.tick() for _ in range(80)]
    first_dr = actions.index(DEAD_RECKONING)
    first_hold = actions.index(HOLD_HEADING)
    assert (first_hold - first_dr) * DT == pytest.approx(5.0 + DT, abs=1e-6)


def test_frozen_heading_only_while_the_rate_says_turning():
    feed = Feed()
    feed.rate_of_turn(0.0)
    feed.tick(10)
    feed.heading_step = 0.0  # identical values
    feed.tick(30)
    assert "alarm.heading.frozen" not in feed.names()  # going straight: a steady gyro is no fault
    feed.rate_of_turn(0.5)
    feed.tick(9)
    assert "alarm.heading.frozen" not in feed.names()
    assert feed.tick(2) == MIDSHIPS
    assert "alarm.heading.frozen" in feed.names()
    feed.heading_step = 0.05
    feed.tick(2)
    assert "alarm.heading.frozen.cleared" in feed.names()


def test_invalid_mode_and_degraded_and_refused_fixes():
    feed = Feed()
    feed.tick(10)
    feed.judged_heading(11.0, "E")  # estimated: not a heading that steers (hil.base.fix_quality)
    assert feed.tick() == MIDSHIPS or "alarm.heading.invalid" in feed.names()
    feed.tick(3)
    assert "alarm.heading.invalid.cleared" in feed.names()
    feed.fix_quality = 1
    feed.tick(5)
    assert "alarm.position.degraded" in feed.names() and feed.matrix.action == DEAD_RECKONING
    feed.fix_quality = 2
    feed.tick(10)
    assert feed.matrix.action == NORMAL
    # the plausibility gates' input: two refusals in a row raise, two used fixes clear
    jump = Verdict(False, Reason.JUMP, "fix 40.0 m from the predicted position")
    feed.matrix.fix(feed.t, 2, jump)
    feed.matrix.fix(feed.t + 0.5, 2, jump)
    feed.tick()
    assert "alarm.position.refused" in feed.names() and feed.matrix.action == DEAD_RECKONING
    feed.tick(10)
    assert "alarm.position.refused.cleared" in feed.names()


def test_rudder_not_following_and_actuator_feedback_lost_stop():
    feed = Feed()
    feed.tick(5)
    feed.rudder = 12.0  # the command is 0: a gear at 11.4 deg/s would be at 0
    assert feed.tick(9) == NORMAL
    assert feed.tick(2) == STOP
    feed.rudder = 0.0
    feed.tick(1)
    assert "alarm.actuator.not_following.cleared" in feed.names()
    feed.rudder = None
    assert feed.tick(5) == NORMAL
    assert feed.tick(1) == STOP and "alarm.actuator.link_lost" in feed.names()


def test_outside_observations_raise_alarm_only_alarms():
    feed = Feed()
    feed.tick(5)
    for name in ("loop.overrun_streak", "log.writer", "disk.nearly_full"):
        feed.matrix.observe(name, f"{name} test cause")
    assert feed.tick() == NORMAL
    assert {"alarm.loop.overrun_streak", "alarm.log.writer", "alarm.disk.nearly_full"} <= set(feed.names())
    feed.matrix.observe("log.writer", None)
    feed.tick()
    assert "alarm.log.writer.cleared" in feed.names()
    feed.matrix.observe("actuator.link_lost", "no vehicle heartbeat")
    assert feed.tick() == STOP
    with pytest.raises(ValueError):
        feed.matrix.observe("heading.missing", "not observed outside")


def test_the_vehicle_refusing_to_be_commanded_stops_and_clears_with_the_link():
    """actuator.disarmed and actuator.wrong_mode, observed on the link, each call for stop by
    itself: clearing one while the other holds keeps the stop."""
    feed = Feed()
    feed.tick(5)
    feed.matrix.observe("actuator.disarmed", "vehicle disarmed in MANUAL; commands are not applied")
    assert feed.tick() == STOP
    assert feed.names()[-3:] == ["actuator.disarmed", "alarm.actuator.disarmed", "failsafe.stop"]
    observed = feed.last_records[0].message
    assert observed["observed"] is True and observed["level"] == 1  # debug: the alarm says it
    assert feed.matrix.active["actuator.disarmed"][1] == ("vehicle disarmed in MANUAL; "
                                                          "commands are not applied")
    assert ALARMS["actuator.disarmed"].level == ALARMS["actuator.wrong_mode"].level == "error"
    feed.matrix.observe("actuator.wrong_mode", "vehicle in HOLD, rc_override needs MANUAL")
    assert feed.tick() == STOP
    feed.matrix.observe("actuator.disarmed", None)
    assert feed.tick(3) == STOP  # the wrong mode still holds
    assert "alarm.actuator.disarmed.cleared" in feed.names()
    assert feed.matrix.names == ("actuator.wrong_mode",)
    feed.matrix.observe("actuator.wrong_mode", None)
    assert feed.tick() == NORMAL
    assert feed.names()[-3:] == ["actuator.wrong_mode", "alarm.actuator.wrong_mode.cleared",
                                 "failsafe.normal"]
    assert feed.last_records[0].message["observed"] is False


def test_a_refused_command_and_a_second_vehicle_are_alarms_only():
    feed = Feed()
    feed.tick(5)
    feed.matrix.observe("actuator.command_refused", "MAV_CMD_DO_SET_MODE answered DENIED")
    feed.matrix.observe("actuator.second_vehicle", "another vehicle 2:1 on the link; not believed")
    assert feed.tick(10) == NORMAL
    assert {"alarm.actuator.command_refused", "alarm.actuator.second_vehicle"} <= set(feed.names())
    assert feed.matrix.names == ("actuator.command_refused", "actuator.second_vehicle")
    feed.matrix.observe("actuator.command_refused", None)
    feed.tick()
    assert feed.matrix.names == ("actuator.second_vehicle",)
    # alarm only: nothing to acknowledge before track control, even when the mission asks for it
    ack = Feed(FailsafeSettings(acknowledge=True))
    ack.tick(5)
    ack.matrix.observe("actuator.second_vehicle", "another vehicle 2:1 on the link; not believed")
    assert ack.tick(20) == NORMAL and not ack.matrix.awaiting_ack


def test_a_disarmed_vehicle_is_held_stopped_until_acknowledged_after_it_is_armed_again():
    feed = Feed(FailsafeSettings(acknowledge=True))
    feed.tick(5)
    feed.matrix.observe("actuator.disarmed", "vehicle disarmed in MANUAL; commands are not applied")
    assert feed.tick() == STOP
    feed.matrix.acknowledge(feed.t)    # seen while still disarmed: that raise is acknowledged
    assert feed.tick(3) == STOP        # ... but the cause holds
    feed.matrix.observe("actuator.disarmed", None)
    assert feed.tick() == NORMAL       # back as soon as it is armed
    feed.matrix.observe("actuator.disarmed", "vehicle disarmed in MANUAL; commands are not applied")
    assert feed.tick() == STOP
    feed.matrix.observe("actuator.disarmed", None)
    assert feed.tick(10) == STOP       # armed again, nobody acknowledged this raise
    assert "alarm.actuator.disarmed.cleared" in feed.names() and feed.matrix.awaiting_ack
    feed.matrix.acknowledge(feed.t, "test")
    assert feed.tick() == NORMAL


def test_the_link_feedback_alarms_are_alarms_only():
    """feedback_stale and feedback_missing, the link's, are told: the step's own judgement of the
    feedback (its timeout: link_lost; not_following) is what stops the boat."""
    feed = Feed()
    feed.tick(5)
    for name in ("actuator.feedback_stale", "actuator.feedback_missing"):
        feed.matrix.observe(name, "feedback 0.61 s old (limit 0.5 s)")
    assert feed.tick(10) == NORMAL
    assert feed.matrix.names == ("actuator.feedback_missing", "actuator.feedback_stale")
    assert {"alarm.actuator.feedback_stale", "alarm.actuator.feedback_missing"} <= set(feed.names())


def test_the_logged_observations_fed_back_give_the_same_alarms_at_the_same_ticks():
    """What replay does (hil.replay.gateway): a second matrix given the same samples but the
    observations and acknowledgements only as the first one logged them raises, clears and acts
    alike, tick for tick, also where the link's heartbeat loss overlaps the feedback timeout."""
    script = {  # tick: what the run saw outside the core before that tick
        12: [("actuator.disarmed", "vehicle disarmed in MANUAL; commands are not applied")],
        14: [("loop.overrun_streak", "5 loop overruns in a row (limit 5)")],
        15: [("loop.overrun_streak", "6 loop overruns in a row (limit 5)")],  # text only changes
        16: [("loop.overrun_streak", None)],
        20: [("actuator.disarmed", None)],
        24: ["ack"],
        40: [("actuator.link_lost", "no vehicle heartbeat (the MAVLink link is lost)")],
        46: [("actuator.link_lost", None)],
        60: [("actuator.second_vehicle", "another vehicle 2:1 on the link; not believed")],
    }
    no_feedback = range(30, 50)  # the feedback times out first, the heartbeat goes and comes back,
                                 # then the feedback: one link_lost from tick 35 to 50

    def run(feed_back: list[tuple[float, str, dict]] | None) -> tuple[list, list]:
        feed, actions, logged = Feed(FailsafeSettings(acknowledge=True)), [], []
        for k in range(1, 80):
            t = round(k * DT, 9)
            if feed_back is None:  # the run: what it saw
                for item in script.get(k, []):
                    if item == "ack":
                        feed.matrix.acknowledge(t, "test operator")
                    else:
                        feed.matrix.observe(*item)
            for t_logged, name, message in feed_back or ():  # replay: what the run logged
                if t_logged == t and observation_of(message) is not None:
                    feed.matrix.observe(*observation_of(message))
                elif t_logged == t and acknowledged_by(name, message["message"]) is not None:
                    feed.matrix.acknowledge(t, acknowledged_by(name, message["message"]))
            feed.rudder = None if k in no_feedback else 0.0
            actions.append(feed.tick())
            logged += [(r.t_s, r.message["name"], r.message) for r in feed.last_records]
        return actions, logged

    actions, events = run(None)
    replayed_actions, replayed_events = run(events)
    assert replayed_events == events and replayed_actions == actions
    names = [n for _, n, _ in events]
    assert {"alarm.actuator.disarmed", "alarm.actuator.link_lost", "failsafe.acknowledged",
            "alarm.actuator.second_vehicle", "alarm.loop.overrun_streak.cleared"} <= set(names)
    observed = [m for _, _, m in events if m.get("observed") is not None]
    assert [m["name"] for m in observed if m["observed"]].count("loop.overrun_streak") == 1  # the
    # appearing, not each new text
    link_lost = [t for t, n, _ in events if n.startswith("alarm.actuator.link_lost")]
    assert link_lost == [3.5, 5.0]  # raised by the feedback timeout, the heartbeat loss inside it


def test_acknowledgement_before_track_control_when_the_mission_asks():
    feed = Feed(FailsafeSettings(acknowledge=True))
    feed.tick(10)
    feed.heading = None
    assert feed.tick(5) == MIDSHIPS
    feed.heading = 10.0
    assert feed.tick(20) == MIDSHIPS  # cause cleared, nobody acknowledged
    assert feed.matrix.awaiting_ack and "failsafe.awaiting_ack" in feed.names()
    feed.matrix.acknowledge(feed.t, "test")
    assert feed.tick() == NORMAL
    assert feed.names()[-2:] == ["failsafe.acknowledged", "failsafe.normal"]


def test_acknowledging_while_the_cause_is_active_does_not_resume_early():
    feed = Feed(FailsafeSettings(acknowledge=True))
    feed.tick(10)
    feed.heading = None
    feed.tick(5)
    feed.matrix.acknowledge(feed.t)
    assert feed.tick(5) == MIDSHIPS
    feed.heading = 10.0
    assert feed.tick() == NORMAL  # acknowledged already: back once the cause has cleared


def test_not_closing_judges_windows_not_noise():
    judge = NotClosing(limit=10.0, hold_s=2.0, closing_per_s=0.05)
    # 15 m off and closing at 0.4 m/s (a leg switch): never exceeded
    assert not any(judge.exceeded(k * DT, 15.0 - 0.4 * k * DT) for k in range(100))
    judge = NotClosing(limit=10.0, hold_s=2.0, closing_per_s=0.05)
    results = [judge.exceeded(k * DT, 15.0 + (0.3 if k % 2 else -0.3)) for k in range(30)]
    assert results.index(True) == 20  # held (noise around 15 m) for 2 s


def test_bounded_rudder_never_steps():
    assert bounded_rudder(20.0, 0.0, 11.4, 0.1) == pytest.approx(18.86)
    assert bounded_rudder(0.5, 0.0, 11.4, 0.1) == 0.0


def bundled_with_failsafe(lines: str) -> str:
    """The bundled mission's text with these [failsafe] lines added to its own [failsafe] table."""
    source = load_mission().source_text
    if "\n[failsafe]\n" in source:
        return source.replace("\n[failsafe]\n", f"\n[failsafe]\n{lines}\n", 1)
    return source + f"\n[failsafe]\n{lines}\n"


@pytest.mark.parametrize("text, field", [
    ("heading_timeout_s = 0", "failsafe.heading_timeout_s"),
    ('fix_qualities = "29"', "failsafe.fix_qualities"),
    ('heading_modes = "V"', "failsafe.heading_modes"),
    ("overrun_streak = 0", "failsafe.overrun_streak"),
    ("acknowledge = 1", "failsafe.acknowledge"),
])
def test_bad_failsafe_values_are_refused_with_their_field(tmp_path, text, field):
    source = bundled_with_failsafe(text)
    path = tmp_path / "m.toml"
    path.write_text(source)
    with pytest.raises(ConfigError) as error:
        load_mission(path)
    assert error.value.field == field


def test_failsafe_settings_load_from_the_mission(tmp_path):
    path = tmp_path / "m.toml"
    path.write_text(bundled_with_failsafe("heading_timeout_s = 0.2\nacknowledge = true"))
    settings = load_mission(path).failsafe
    # the bundled mission's own [failsafe] (its off-track limit) kept, the two lines added
    assert settings == dataclasses.replace(load_mission().failsafe, heading_timeout_s=0.2,
                                           acknowledge=True)
