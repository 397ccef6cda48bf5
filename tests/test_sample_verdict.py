"""One verdict per sample (issue 20 part 1): for every GGA quality 0-8 and THS mode A/E/M/S/V, real
sentences through the real decoder (hil.run.intake) into the real step, and the gate, the filter,
the counts (/diagnostics) and the alarm matrix all say the same of each: used exactly when the
table of hil.base.fix_quality (or the mission's choice) says it steers. And the gate's clock
follows the fixes the filter took; one fix costs one prediction and one local conversion."""
from __future__ import annotations

import dataclasses
from collections import Counter

import pytest

from drivers.nmea import nmea_checksum
from hil.base.fix_quality import GGA_QUALITIES, THS_MODES
from hil.config.mission import load_mission
from hil.core.alarms import DEAD_RECKONING, MIDSHIPS, NORMAL
from hil.core.step import Gateway
from hil.run.intake import Intake

TICK_S = 0.1


def sentence(body: str) -> bytes:
    """$body*HH CR LF with its checksum."""
    return b"$%s*%02X\r\n" % (body.encode("ascii"), nmea_checksum(body.encode("ascii")))


def ddmm(value_deg: float, degree_digits: int) -> str:
    degrees = int(value_deg)
    return f"{degrees:0{degree_digits}d}{(value_deg - degrees) * 60.0:08.5f}"


class Boat:
    """A gateway on the default mission (or one with these [failsafe] fields), fed GGA at 2 Hz and
    THS at 10 Hz from a boat lying still at the route's start, and what it did with them."""

    def __init__(self, **failsafe) -> None:
        mission = load_mission()
        if failsafe:
            mission = dataclasses.replace(
                mission, failsafe=dataclasses.replace(mission.failsafe, **failsafe))
        self.gateway = Gateway(mission)
        self.intake = Intake()
        self.frame = mission.frame
        self.k = 0
        self.taken: Counter[str] = Counter()  # what reached the filter
        self.records = []
        estimator = self.gateway.estimator
        for name in ("update_position", "update_heading"):
            self._count(estimator, name)

    def _count(self, estimator, name: str) -> None:
        real = getattr(estimator, name)

        def counted(*args, **kwargs):
            self.taken[name] += 1
            return real(*args, **kwargs)
        setattr(estimator, name, counted)

    @property
    def t_s(self) -> float:
        return round(self.k * TICK_S, 9)

    def gga(self, quality: int, north_m: float = 0.0, east_m: float = 0.0) -> bytes:
        lat_deg, lon_deg = self.frame.to_geodetic(north_m, east_m)
        return sentence(f"GPGGA,{100000 + self.k // 10:06d}.00,{ddmm(lat_deg, 2)},N,"
                        f"{ddmm(lon_deg, 3)},E,{quality},09,0.9,100.0,M,29.0,M,,")

    def ths(self, mode: str, heading_deg: float = 0.0) -> bytes:
        return sentence(f"HETHS,{heading_deg:.2f},{mode}")

    def tick(self, gga: bytes | None = None, ths: bytes | None = None) -> None:
        """One tick: the sentences given (b"": none; by default a DGPS fix every 5th tick, an
        autonomous heading every tick), then the step."""
        self.k += 1
        if gga is None:
            gga = self.gga(2) if self.k % 5 == 0 else b""
        samples = []
        for source, line in (("dgps", gga), ("gyro", self.ths("A") if ths is None else ths)):
            if line:
                sample, records = self.intake.receive(source, self.t_s, line)
                self.records += records
                if sample is not None:
                    samples.append(sample)
        self.records += self.gateway.step(self.t_s, samples).records

    def counts(self, sensor: str) -> dict:
        """The gate's counts as /diagnostics carries them."""
        diagnostics = self.intake.diagnostics(self.t_s, self.gateway.plausibility)
        return diagnostics.message["plausibility"][sensor]

    def sailing(self) -> Boat:
        """20 s of healthy sensors: the filter has its fixes and headings, no alarm."""
        for _ in range(200):
            self.tick()
        assert self.gateway.mode == NORMAL and self.gateway.alarms.names == ()
        return self


def events(boat: Boat, name: str) -> list:
    return [r for r in boat.records if r.topic == "/events" and r.message["name"] == name]


# the defaults (docs/nmea.md): the alarm each refused quality or mode raises
QUALITY_ALARM = {0: "position.no_fix", 1: "position.degraded", 2: None, 3: "position.degraded",
                 4: None, 5: None, 6: "position.degraded", 7: "position.refused",
                 8: "position.refused"}
MODE_ALARM = {"A": None, "E": "heading.invalid", "M": "heading.invalid", "S": "heading.invalid",
              "V": "heading.invalid"}


@pytest.mark.parametrize("quality", sorted(GGA_QUALITIES))
def test_each_gga_quality_is_judged_alike_by_gate_filter_counts_and_alarms(quality):
    boat = Boat().sailing()
    usable = GGA_QUALITIES[quality].usable
    assert usable == (quality in (2, 4, 5))
    before, taken, fixes_logged = boat.counts("dgps"), boat.taken["update_position"], \
        len([r for r in boat.records if r.topic == "/dgps/fix"])
    for _ in range(3):  # 1.5 s of fixes of this quality: more than the alarms' counts need
        for k in range(5):
            boat.tick(gga=boat.gga(quality) if k == 4 else b"")
    after = boat.counts("dgps")
    # gate and counts: used exactly the fixes the filter took
    assert after["used"] - before["used"] == (3 if usable else 0)
    assert boat.taken["update_position"] - taken == after["used"] - before["used"]
    assert len([r for r in boat.records if r.topic == "/dgps/fix"]) - fixes_logged == \
        after["used"] - before["used"]
    refused = after["refused"].get("quality", 0) - before["refused"].get("quality", 0)
    assert refused == (0 if usable or quality == 0 else 3)  # 0 is the decoder's "no fix"
    if quality == 0:
        assert boat.intake.counts["dgps"]["rejected"]["GPGGA: no fix"] == 3
    # alarms: none for a fix that steers, the table's alarm and dead reckoning for the others
    alarm = QUALITY_ALARM[quality]
    assert boat.gateway.alarms.names == (() if alarm is None else (alarm,))
    assert boat.gateway.mode == (NORMAL if usable else DEAD_RECKONING)


@pytest.mark.parametrize("mode", sorted(THS_MODES))
def test_each_ths_mode_is_judged_alike_by_gate_filter_counts_and_alarms(mode):
    boat = Boat().sailing()
    usable = THS_MODES[mode].usable
    assert usable == (mode == "A")
    before, taken = boat.counts("gyro"), boat.taken["update_heading"]
    for _ in range(5):
        boat.tick(ths=boat.ths(mode))
    after = boat.counts("gyro")
    assert after["used"] - before["used"] == (5 if usable else 0)
    assert boat.taken["update_heading"] - taken == after["used"] - before["used"]
    refused = after["refused"].get("mode", 0) - before["refused"].get("mode", 0)
    assert refused == (0 if usable or mode == "V" else 5)  # V is the decoder's "invalid"
    alarm = MODE_ALARM[mode]
    assert boat.gateway.alarms.names == (() if alarm is None else (alarm,))
    assert boat.gateway.mode == (NORMAL if usable else MIDSHIPS)


def test_the_mission_may_steer_on_gps_and_estimated_headings_and_then_all_four_agree():
    boat = Boat(fix_qualities="1245", heading_modes="AE").sailing()
    before = (boat.counts("dgps")["used"], boat.counts("gyro")["used"], dict(boat.taken))
    for k in range(10):
        boat.tick(gga=boat.gga(1) if k % 5 == 4 else b"", ths=boat.ths("E"))
    assert boat.counts("dgps")["used"] - before[0] == 2 == \
        boat.taken["update_position"] - before[2]["update_position"]
    assert boat.counts("gyro")["used"] - before[1] == 10 == \
        boat.taken["update_heading"] - before[2]["update_heading"]
    assert boat.gateway.alarms.names == () and boat.gateway.mode == NORMAL


def test_the_gates_clock_follows_the_fixes_the_filter_took():
    """10 s of GPS-only fixes (quality 1, refused), then a DGPS fix 15 m off: the innovation gate's
    Δt runs from the last fix the filter took, 10.5 s before, so its gate has opened to 25.5 m and
    the fix is used. Had the refused fixes moved the gate's clock, Δt would be 0.5 s and the gate
    9.6 m, as it is for the same fix right after a used one (the second boat)."""
    refused_run, fresh = Boat().sailing(), Boat().sailing()
    for k in range(100):
        refused_run.tick(gga=refused_run.gga(1) if k % 5 == 4 else b"")
    for boat in (refused_run, fresh):
        for _ in range(4):
            boat.tick(gga=b"")
        boat.tick(gga=boat.gga(2, east_m=15.0))
    assert refused_run.counts("dgps")["refused"] == {"quality": 20}
    assert not events(refused_run, "dgps.refused.jump")
    assert refused_run.taken["update_position"] == 40 + 1
    jump = events(fresh, "dgps.refused.jump")
    assert len(jump) == 1 and "beyond the gate of 9.6 m" in jump[0].message["message"]
    assert fresh.taken["update_position"] == 40


def test_one_fix_is_predicted_once_and_converted_to_local_once(monkeypatch):
    boat = Boat().sailing()
    calls: Counter[str] = Counter()
    gateway = boat.gateway

    class Counted:
        """The estimator, counting the step's calls to predict (not its own inside an update)."""

        def __init__(self, inner) -> None:
            self._inner = inner

        def predict(self, t_s: float) -> None:
            calls["predict"] += 1
            self._inner.predict(t_s)

        def __getattr__(self, name: str):
            return getattr(self._inner, name)

    to_local = gateway.frame.to_local

    def counted_to_local(lat_deg: float, lon_deg: float):
        calls["to_local"] += 1
        return to_local(lat_deg, lon_deg)

    for _ in range(4):
        boat.tick()
    monkeypatch.setattr(gateway, "estimator", Counted(gateway.estimator))
    monkeypatch.setattr(gateway.frame, "to_local", counted_to_local)
    boat.tick(ths=b"")  # the tick of a fix (k % 5 == 0), without a heading
    assert boat.taken["update_position"] == 41
    assert calls == {"predict": 2, "to_local": 1}  # one for the fix, one for the tick
