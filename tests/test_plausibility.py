"""hil.core.plausibility: the gates between decoded samples and the filter, on their own."""
from __future__ import annotations

import math

import pytest

from hil.base.frames import LocalFrame
from hil.base.samples import Heading, PositionFix, PositionSigma, RateOfTurn
from hil.config.mission import load_mission
from hil.config.strict_toml import ConfigError
from hil.core.alarms import FailsafeSettings
from hil.core.plausibility import EVENT_INTERVAL_S, Plausibility, PlausibilitySettings

USE, REFUSE, REINITIALISE = "use", "refuse", "reinitialise"

FRAME = LocalFrame(53.596, 19.563)
ROUTE = ((0.0, 0.0), (400.0, 0.0), (600.0, 120.0), (700.0, 400.0))


def gate(**settings) -> Plausibility:
    return Plausibility(PlausibilitySettings(**settings), FRAME, ROUTE)


def check(plausibility: Plausibility, sample, predicted, records) -> str:
    """The gate's verdict on a sample, as one word."""
    verdict = plausibility.judge(sample, predicted, records)
    return REINITIALISE if verdict.reinitialise else USE if verdict.usable else REFUSE


def fix(t_s, north_m, east_m, quality=2):
    lat, lon = FRAME.to_geodetic(north_m, east_m)
    return PositionFix(t_s=t_s, lat_deg=lat, lon_deg=lon, quality=quality, num_satellites=9,
                       hdop=0.9, utc_s=None)


def test_area_is_the_route_box_grown_by_the_margin():
    plausibility = gate()
    area = plausibility.area
    assert (area.north_min_m, area.north_max_m, area.east_min_m, area.east_max_m) == \
        (-2000.0, 2700.0, -2000.0, 2400.0)
    records = []
    assert check(plausibility, fix(0.0, 2699.0, 0.0), None, records) == USE
    assert check(plausibility, fix(0.5, 2701.0, 0.0), None, records) == REFUSE
    assert [r.message["name"] for r in records] == ["dgps.refused.area"]
    assert records[0].message["level"] == 4


def test_a_first_fix_outside_the_area_is_never_used():
    plausibility, records = gate(), []
    for k in range(100):  # self-consistent, but outside: the area is never re-initialised
        assert check(plausibility, fix(k * 0.5, 9e6, 0.0), None, records) == REFUSE
    assert plausibility.dgps.used == 0 and plausibility.dgps.refused == {"area": 100}
    assert plausibility.dgps.refusing and plausibility.dgps.consecutive == 100


def test_innovation_gate_radius_and_refusal():
    plausibility, records = gate(), []
    assert check(plausibility, fix(0.0, 100.0, 0.0), None, records) == USE
    # gate at dt = 0.5 s: sqrt(18.42 * (1 + 4 + (0.5 * 0.1 * 0.25)^2)) = 9.60 m
    assert check(plausibility, fix(0.5, 100.0, 9.5), (100.0, 0.0), records) == USE
    assert check(plausibility, fix(1.0, 100.0, 9.8), (100.0, 0.0), records) == REFUSE
    assert "beyond the gate of 9.6 m" in records[-1].message["message"]
    assert records[-1].message["name"] == "dgps.refused.jump"
    # after 30 s without a fix used the prediction may have drifted: the gate has opened
    assert check(plausibility, fix(30.5, 100.0, 150.0), (100.0, 0.0), records) == USE


def test_self_consistent_jumps_reinitialise_after_n():
    plausibility, records = gate(reinit_after=5), []
    check(plausibility, fix(0.0, 100.0, 0.0), None, records)
    verdicts = [check(plausibility, fix(0.5 * k, 100.0 + 0.4 * k, 300.0), (100.0 + 0.4 * k, 0.0),
                                   records) for k in range(1, 6)]
    assert verdicts == [REFUSE] * 4 + [REINITIALISE]
    # the step has reset the filter onto the new position: its prediction is there now
    assert check(plausibility, fix(3.0, 102.4, 300.0), (102.4, 300.0), records) == USE
    assert plausibility.dgps.reinitialised == 1
    assert [r.message["name"] for r in records] == ["dgps.refused.jump", "dgps.reinitialised"]


def test_inconsistent_jumps_never_reinitialise():
    plausibility, records = gate(reinit_after=5), []
    check(plausibility, fix(0.0, 100.0, 0.0), None, records)
    for k in range(1, 60):  # multipath: each jump somewhere else
        side = 300.0 if k % 2 else -300.0
        assert check(plausibility, fix(0.5 * k, 100.0, side), (100.0, 0.0), records) == REFUSE
    assert plausibility.dgps.reinitialised == 0


def test_quality_6_7_8_refused_with_a_distinct_first_event():
    plausibility, records = gate(), []
    for k, quality in enumerate((8, 8, 6, 8)):
        assert check(plausibility, fix(k * 0.5, 0.0, 0.0, quality), None, records) == REFUSE
    names = [(r.message["name"], r.message["level"]) for r in records]
    # 8 (not of the boat: an error), then 6 (the receiver's own degraded position: a warning)
    assert names == [("dgps.refused.quality", 4), ("dgps.refused.quality", 3)]
    assert "simulator" in records[0].message["message"]
    assert "dead reckoning" in records[1].message["message"]
    assert plausibility.dgps.detail == {"quality 8 (simulator)": 3, "quality 6 (dead reckoning)": 1}


def test_refusal_events_are_rate_limited_with_the_count_held_back():
    plausibility, records = gate(), []
    for k in range(100):  # 50 s of fixes 9 000 km away at 2 Hz
        check(plausibility, fix(k * 0.5, -9e6, 0.0), None, records)
    times = [r.t_s for r in records]
    assert times == [0.0, 10.0, 20.0, 30.0, 40.0]
    assert "(19 more since the last such event)" in records[1].message["message"]
    assert EVENT_INTERVAL_S == 10.0


def test_heading_gate_turn_rate_and_reinitialisation():
    plausibility, records = gate(reinit_after=4), []
    assert check(plausibility, Heading(0.0, 10.0, "A"), None, records) == USE
    assert check(plausibility, Heading(0.1, 13.9, "A"), None, records) == USE  # 3 + 10 * 0.1 = 4
    assert check(plausibility, Heading(0.2, 40.0, "A"), None, records) == REFUSE
    assert check(plausibility, Heading(0.3, 40.1, "A"), None, records) == REFUSE
    assert check(plausibility, Heading(0.4, 40.2, "A"), None, records) == REFUSE
    assert check(plausibility, Heading(0.5, 40.3, "A"), None, records) == REINITIALISE
    assert check(plausibility, Heading(0.6, 40.4, "A"), None, records) == USE
    assert [r.message["name"] for r in records] == ["gyro.refused.jump", "gyro.reinitialised"]
    # across ±180
    assert check(plausibility, Heading(20.0, 179.0, ""), None, records) == USE  # 19.4 s later
    assert check(plausibility, Heading(20.1, -179.0, ""), None, records) == USE


def test_heading_modes_rates_and_non_finite_values():
    plausibility, records = gate(), []
    assert check(plausibility, Heading(0.0, 10.0, "S"), None, records) == REFUSE
    assert check(plausibility, Heading(0.1, 10.0, "M"), None, records) == REFUSE
    assert check(plausibility, Heading(0.2, 10.0, "E"), None, records) == REFUSE  # estimated
    assert check(plausibility, Heading(0.3, math.nan, "A"), None, records) == REFUSE
    assert check(plausibility, RateOfTurn(0.3, 12.0), None, records) == REFUSE
    assert check(plausibility, RateOfTurn(0.3, math.inf), None, records) == REFUSE
    assert check(plausibility, RateOfTurn(0.3, -2.0), None, records) == USE
    assert check(plausibility, PositionSigma(0.3, math.nan, 0.5, None), None, records) == REFUSE
    assert check(plausibility, fix(0.3, math.nan, 0.0), None, records) == REFUSE
    assert plausibility.gyro.refused == {"mode": 3, "value": 2, "rate": 1}
    assert plausibility.counts()["dgps"]["refused"] == {"value": 2}


def test_settings_come_from_the_mission_and_are_checked(tmp_path):
    text = (tmp_path / "m.toml")
    base = load_mission().source_text
    text.write_text(base + "\n[plausibility]\noperating_margin_m = 500.0\nreinit_after = 4\n")
    mission = load_mission(text)
    assert mission.plausibility.operating_margin_m == 500.0 and mission.plausibility.reinit_after == 4
    text.write_text(base + "\n[plausibility]\nreinit_after = 1\n")
    with pytest.raises(ConfigError, match=r"plausibility.reinit_after: must be >= 2"):
        load_mission(text)
    text.write_text(base + "\n[plausibility]\nmax_speed_m_s = -1.0\n")
    with pytest.raises(ConfigError, match=r"max_speed_m_s: must be > 0"):
        load_mission(text)


def test_the_mission_chooses_the_qualities_and_modes_that_steer():
    plausibility = Plausibility(PlausibilitySettings(), FRAME, ROUTE,
                                FailsafeSettings(fix_qualities="1245", heading_modes="AE"))
    records = []
    assert check(plausibility, fix(0.0, 0.0, 0.0, quality=1), None, records) == USE
    assert check(plausibility, fix(0.5, 0.0, 0.0, quality=3), None, records) == REFUSE
    assert check(plausibility, Heading(0.0, 10.0, "E"), None, records) == USE
    assert check(plausibility, Heading(0.1, 10.0, "M"), None, records) == REFUSE
    assert "qualities 1, 2, 4, 5" in records[0].message["message"]


def test_frozen_heading_only_while_the_rate_says_turning():
    """Identical headings for frozen_heading_s (1 s) while the last rate of turn is at least
    frozen_rate_deg_s (0.2 deg/s): refused as frozen until the value changes again."""
    plausibility, records = gate(), []
    verdicts = []

    def headings(start_s: float, n: int, heading_deg: float) -> None:
        for k in range(n):
            verdicts.append(check(plausibility, Heading(round(start_s + 0.1 * k, 9), heading_deg, "A"),
                                  None, records))

    check(plausibility, RateOfTurn(0.0, 0.0), None, records)
    headings(0.0, 30, 10.0)  # going straight: a steady gyro is no fault
    assert verdicts == [USE] * 30
    check(plausibility, RateOfTurn(3.0, 0.5), None, records)
    verdicts.clear()
    headings(3.0, 12, 10.0)  # unchanged since 2.9 s: frozen from 3.9 s
    assert verdicts == [USE] * 9 + [REFUSE] * 3
    assert plausibility.gyro.refused == {"frozen": 3}
    assert records[-1].message["name"] == "gyro.refused.frozen"  # the first (then rate-limited)
    assert "10.00° unchanged for 1.0 s while turning at +0.50 °/s" in records[-1].message["message"]
    plausibility.rate_of_turn_lost()  # once frozen, frozen whatever the rate says, until it moves
    headings(4.2, 1, 10.0)
    headings(4.3, 1, 10.05)
    assert verdicts[-2:] == [REFUSE, USE]
