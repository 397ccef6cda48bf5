"""Simulated DGPS receiver and gyrocompass that speak real NMEA 0183.

Each simulator is polled with the true state at every plant step. It samples the truth at its own
instants t_k = k / rate_hz (the first poll at or after t_k supplies the state, so the sampling error
is at most one plant step), adds Gaussian noise, and hands back the sentences whose emission time
t_k + latency_s has come, as (t_emit_s, sentence bytes with CR LF). The bytes are those
pynmeagps's ``NMEAMessage(...).serialize()`` gives for the same fields (tests/test_sensors.py
compares them), formatted directly (``sim.nmea_text``) because building a pynmeagps message per
sentence was a fifth of a lockstep run; the decoder (:mod:`drivers.nmea`) reads them exactly as it
reads a real receiver's.

Noise is white and Gaussian, drawn from the ``numpy.random.Generator`` given (the sensor's own: it
draws a block ahead, see ``_GaussianNoise``): the same seed and the same sequence of polls give the
same bytes.

Settings not in the papers (the brief lists the DGPS and gyro accuracy among the lost figures),
chosen here and kept as settings:

- DGPS: 2 Hz, σ = 0.5 m per horizontal axis (north and east each; DRMS = √2 σ = 0.71 m,
  2DRMS ≈ 1.4 m at 95 %), 0.1 s latency. That is a code-phase receiver with beacon or SBAS
  corrections on an open lake; 2 Hz gives a fix every 0.4 m at the trial speed of 0.8 m/s, finer
  than the noise, and leaves the filter (about 10 Hz) to predict between fixes. The latency is the
  receiver's solution and output delay; the sentence's UTC time is the measurement instant
  (epoch + t_k), so a consumer can see it.
- Gyrocompass: 10 Hz, σ = 0.1°, 0.02 s latency; ROT at 5 Hz with σ = 0.02 °/s (1.2 °/min).
  Marine gyrocompasses are commonly specified at 0.1° · sec(latitude) static, ≈ 0.17° at 53.6° N,
  so 0.1° is a good unit; raise sigma_deg to study a worse one. ROT at half the heading rate keeps
  the three sentences (about 55 bytes per heading sample) well inside a 38 400 Bd link.

Outages (intervals [t_start, t_end) of sample time) model a receiver that has lost its fix or a
gyro that has lost its reference: the DGPS sends GGA with quality 0 and empty position and RMC with
status V (as u-blox and Trimble receivers do; no GST), the gyro sends THS with mode V and ROT with
status V and no HDT (HDT has no validity field, so gyros stop sending it).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from datetime import datetime
from typing import Annotated

import numpy as np

from drivers.nmea import nmea_checksum
from hil.base.frames import LocalFrame
from hil.base.ranges import Range
from sim.nmea_text import (
    TAILS,
    UtcClock,
    angle_field,
    nmea_sentence,
    on_dmm_grid,
    position_text,
    sealed,
)
from sim.truth import Truth

KNOT_M_S = 1852.0 / 3600.0
"""One international knot in m/s (exact by definition of the nautical mile)."""

_SCHEDULE_TOLERANCE_S = 1e-9  # k / rate_hz and the plant's t_s are floats: a sample is not missed by an ulp

Sentence = tuple[float, bytes]
"""(t_emit_s, sentence bytes with CR LF)."""


def _check_outages(outages: tuple[tuple[float, float], ...]) -> None:
    for t_start_s, t_end_s in outages:
        if not t_start_s < t_end_s:
            raise ValueError(f"outage ({t_start_s}, {t_end_s}) does not end after it starts")


def _check_talker(talker: str) -> None:
    if len(talker) != 2 or not talker.isalpha() or not talker.isupper():
        raise ValueError(f"talker {talker!r} is not two upper-case letters")


@dataclass(frozen=True)
class DgpsConfig:
    """DGPS receiver settings (see the module docstring for why these defaults).

    sigma_m is the 1-σ error of each horizontal axis (north, east), reported as GST σlat = σlon;
    sigma_velocity_m_s the 1-σ error of each axis of the velocity behind SOG/COG; sigma_altitude_m
    the vertical 1-σ (GGA altitude, GST σalt). altitude_m is the antenna height above the geoid
    (Lake Silm's surface lies about 100 m above sea level), geoid_separation_m the geoid above the
    WGS-84 ellipsoid (about 29 m in northern Poland). diff_age_s and diff_station_id fill the GGA
    differential fields. range_rms_m is GST's RMS of the pseudorange residuals.
    """
    rate_hz: Annotated[float, Range(0.0, 20.0, "GNSS receivers give 1 to 20 fixes/s",
                                    exclusive_minimum=True)] = 2.0
    sigma_m: Annotated[float, Range(0.0, 50.0, "DGPS noise: none to a poor GPS")] = 0.5
    latency_s: Annotated[float, Range(0.0, 5.0, "a fix older than 5 s is lost, not late")] = 0.1
    quality: Annotated[int, Range(1, 8, "GGA fix quality of a fix 1..8; outages give 0")] = 2
    num_satellites: Annotated[int, Range(0, 99, "GGA has two digits of satellites")] = 9
    hdop: Annotated[float, Range(0.0, 99.9, "GGA HDOP field")] = 0.9
    talker: str = "GP"
    outages: Annotated[tuple[tuple[float, float], ...],
                       Range(0.0, 86400.0, "outage start and end times in s within a day")] = ()
    sigma_velocity_m_s: Annotated[float, Range(0.0, 5.0, "velocity noise of a model boat's receiver")] = 0.05
    sigma_altitude_m: Annotated[float, Range(0.0, 100.0, "altitude noise")] = 1.0
    altitude_m: Annotated[float, Range(-500.0, 9000.0, "a lake between the Dead Sea and Everest")] = 100.0
    geoid_separation_m: Annotated[float, Range(-120.0, 120.0,
                                               "the Earth's geoid lies within 110 m of WGS84")] = 29.0
    diff_age_s: Annotated[float, Range(0.0, 999.0, "GGA age of differential corrections")] = 1.0
    diff_station_id: Annotated[int, Range(0, 1023, "GGA differential station ID 0000-1023")] = 0
    range_rms_m: Annotated[float, Range(0.0, 100.0, "GST RMS of the pseudorange residuals")] = 1.0

    def __post_init__(self) -> None:
        if self.rate_hz <= 0.0 or self.latency_s < 0.0:
            raise ValueError(f"rate_hz {self.rate_hz} must be > 0 and latency_s {self.latency_s} >= 0")
        if min(self.sigma_m, self.sigma_velocity_m_s, self.sigma_altitude_m) < 0.0:
            raise ValueError("noise sigmas must be >= 0")
        if not 1 <= self.quality <= 8:
            raise ValueError(f"quality {self.quality} is not a fix (1-8); use outages for 0")
        _check_talker(self.talker)
        _check_outages(self.outages)


@dataclass(frozen=True)
class GyroConfig:
    """Gyrocompass settings: heading as THS (with its validity mode) at rate_hz with 1-σ sigma_deg,
    and as HDT with every hdt_every-th sample (the legacy sentence, at 1 Hz by default, as a
    gyrocompass set up for a THS-aware gateway and an older chart plotter on one line would send);
    rate of turn (ROT) at rot_rate_hz with 1-σ rot_sigma_deg_s (sent in °/min, + to starboard).
    hdt_every = 1 sends HDT with every sample, 0 never."""
    rate_hz: Annotated[float, Range(0.0, 100.0, "gyrocompasses send HDT/THS at 1 to 100 Hz",
                                    exclusive_minimum=True)] = 10.0
    hdt_every: Annotated[int, Range(0, 1000, "one HDT per this many THS (0: none)")] = 10
    sigma_deg: Annotated[float, Range(0.0, 10.0, "heading noise of a gyrocompass")] = 0.1
    talker: str = "HE"
    rot_rate_hz: Annotated[float, Range(0.0, 100.0, "ROT sentences per second", exclusive_minimum=True)] = 5.0
    rot_sigma_deg_s: Annotated[float, Range(0.0, 10.0, "rate-of-turn noise")] = 0.02
    latency_s: Annotated[float, Range(0.0, 5.0, "a heading older than 5 s is lost, not late")] = 0.02
    outages: Annotated[tuple[tuple[float, float], ...],
                       Range(0.0, 86400.0, "outage start and end times in s within a day")] = ()

    def __post_init__(self) -> None:
        if self.rate_hz <= 0.0 or self.rot_rate_hz <= 0.0 or self.latency_s < 0.0:
            raise ValueError("rates must be > 0 and latency_s >= 0")
        if self.hdt_every < 0:
            raise ValueError("hdt_every must be >= 0")
        if min(self.sigma_deg, self.rot_sigma_deg_s) < 0.0:
            raise ValueError("noise sigmas must be >= 0")
        _check_talker(self.talker)
        _check_outages(self.outages)


class _Schedule:
    """Sample instants k / rate_hz; the first poll starts at the first instant not yet past.

    ``next_s`` is the next instant (−inf before the first poll): a sensor compares its poll time
    with it and calls ``due`` only when it is reached, so a poll between samples costs one compare.
    """

    def __init__(self, rate_hz: float) -> None:
        self._rate_hz = rate_hz
        self._next_index: int | None = None
        self.next_s = -math.inf

    def due(self, t_s: float) -> list[tuple[int, float]]:
        """(k, k / rate_hz) of the sample instants reached by t_s and not yet taken, in order."""
        if self._next_index is None:
            self._next_index = max(0, math.ceil(t_s * self._rate_hz - _SCHEDULE_TOLERANCE_S))
            self.next_s = self._next_index / self._rate_hz
        instants = []
        while self.next_s <= t_s + _SCHEDULE_TOLERANCE_S:
            instants.append((self._next_index, self.next_s))
            self._next_index += 1
            self.next_s = self._next_index / self._rate_hz
        return instants


class _Outbox:
    """Sentences waiting for their emission time, kept in emission order (stable: sentence order kept).

    The latency is constant, so new sentences almost always come after the pending ones; the list is
    sorted only when they do not. A stable sort at every put gives the same order as one at take.
    ``first_s`` is the earliest pending emission time (inf when none is pending), so that a poll
    with nothing due costs one compare.
    """

    def __init__(self) -> None:
        self._pending: list[Sentence] = []
        self.first_s = math.inf

    def put(self, t_emit_s: float, sentences: list[bytes]) -> None:
        pending = self._pending
        in_order = not pending or pending[-1][0] <= t_emit_s
        for sentence in sentences:
            pending.append((t_emit_s, sentence))
        if not in_order:
            pending.sort(key=lambda entry: entry[0])
        self.first_s = pending[0][0] if pending else math.inf

    def take(self, t_s: float) -> list[Sentence]:
        """Sentences with t_emit_s <= t_s, by emission time."""
        pending = self._pending
        limit_s = t_s + _SCHEDULE_TOLERANCE_S
        if not pending or pending[0][0] > limit_s:
            return []
        if pending[-1][0] <= limit_s:  # the usual case: everything pending is due
            self._pending, self.first_s = [], math.inf
            return pending
        n_due = 1
        while pending[n_due][0] <= limit_s:
            n_due += 1
        due, self._pending = pending[:n_due], pending[n_due:]
        self.first_s = self._pending[0][0]
        return due


class _GaussianNoise:
    """Zero-mean Gaussian draws N(0, σ²) from a generator's stream of standard normals z.

    numpy's ``Generator.normal(loc, scale)`` is loc + scale · z with z the stream's next standard
    normal, element by element in order (for a list of scales or a size too). Forming 0.0 + σ · z
    from z drawn a block at a time gives the same numbers bit for bit (tests/test_sensors.py checks
    it) without a numpy call per sample: a scalar ``normal`` costs about 2 µs, one with a list of
    three scales 25 µs, a sensor draws one to five per sample. The generator must be this sensor's
    own: the block runs ahead of the draws handed out.
    """

    _BLOCK = 256

    def __init__(self, rng: np.random.Generator) -> None:
        self._rng = rng
        self._block: list[float] = []
        self._next = 0

    def normal(self, sigma: float) -> float:
        """One draw of N(0, sigma²), formed as Generator.normal(0.0, sigma) forms it."""
        if self._next == len(self._block):
            self._block = self._rng.standard_normal(self._BLOCK).tolist()
            self._next = 0
        z = self._block[self._next]
        self._next += 1
        return 0.0 + sigma * z

    def standard(self, count: int) -> list[float]:
        """The next count standard normals z, in the order ``normal`` would take them (a fix takes
        its five in one call); the next block is drawn as soon as this one runs short."""
        start, end = self._next, self._next + count
        if end > len(self._block):
            self._block = self._block[start:] + self._rng.standard_normal(self._BLOCK).tolist()
            start, end = 0, count
        self._next = end
        return self._block[start:end]


def _in_outage(t_s: float, outages: tuple[tuple[float, float], ...]) -> bool:
    return any(t_start_s <= t_s < t_end_s for t_start_s, t_end_s in outages)


_RMC_MODE = {1: "A", 2: "D", 4: "R", 5: "F", 6: "E"}
"""RMC mode indicator for a GGA quality: autonomous, differential, RTK fixed, RTK float, DR."""


class DgpsSim:
    """DGPS receiver: per fix GGA, RMC, GST (UTC = epoch_utc + sample time).

    Field resolutions: time 0.01 s, position 0.00001' (1.9 cm north, 1.1 cm east here), HDOP and
    altitude 0.1, SOG 0.001 kn, COG 0.01°, σ 0.001 m. With them a GGA is 81 bytes with CR LF,
    inside NMEA's 82. The fields that only the configuration sets are formatted once, here.
    """

    def __init__(self, config: DgpsConfig, frame: LocalFrame, rng: np.random.Generator,
                 epoch_utc: datetime) -> None:
        self.config = config
        self._frame = frame
        self._noise = _GaussianNoise(rng)
        self._clock = UtcClock(epoch_utc)
        self._schedule = _Schedule(config.rate_hz)
        self._outbox = _Outbox()
        cfg, sigma = config, f"{config.sigma_m:.3f}"
        self._gga_head = f"{cfg.talker}GGA,"
        self._gga_middle = f"{cfg.quality},{cfg.num_satellites:02d},{cfg.hdop:.1f},"
        self._gga_tail = f",M,{cfg.geoid_separation_m:.1f},M,{cfg.diff_age_s:.1f},{cfg.diff_station_id:04d}"
        self._rmc_head = f"{cfg.talker}RMC,"
        self._rmc_tail = f",,,{_RMC_MODE.get(cfg.quality, 'A')},"
        self._gst_head = f"{cfg.talker}GST,"
        self._gst_tail = (f",{cfg.range_rms_m:.3f},{sigma},{sigma},0.0,{sigma},{sigma},"
                          f"{cfg.sigma_altitude_m:.3f}")

    def poll(self, truth: Truth) -> list[Sentence]:
        """Sample the truth at any fix instant reached; return sentences now due."""
        t_s = truth.t_s
        limit_s = t_s + _SCHEDULE_TOLERANCE_S
        if self._schedule.next_s <= limit_s:
            for _, t_sample_s in self._schedule.due(t_s):
                self._outbox.put(t_sample_s + self.config.latency_s, self._fix(truth, t_sample_s))
        if self._outbox.first_s > limit_s:
            return []
        return self._outbox.take(t_s)

    def _fix(self, truth: Truth, t_sample_s: float) -> list[bytes]:
        cfg = self.config
        time_field, date_field = self._clock.fields(t_sample_s)
        if cfg.outages and _in_outage(t_sample_s, cfg.outages):
            return self._no_fix(time_field, date_field)
        # the draws in their order (north, east, up, the velocity's north and east), each error formed
        # as _GaussianNoise.normal forms it: 0.0 + σ z
        z_north, z_east, z_up, z_velocity_north, z_velocity_east = self._noise.standard(5)
        sigma_m, sigma_velocity_m_s = cfg.sigma_m, cfg.sigma_velocity_m_s
        lat_deg, lon_deg = self._frame.to_geodetic(truth.north_m + (0.0 + sigma_m * z_north),
                                                   truth.east_m + (0.0 + sigma_m * z_east))
        position = position_text(on_dmm_grid(lat_deg), on_dmm_grid(lon_deg))
        course_rad = math.radians(truth.course_over_ground_deg)
        velocity_north_m_s = (truth.speed_over_ground_m_s * math.cos(course_rad)
                              + (0.0 + sigma_velocity_m_s * z_velocity_north))
        velocity_east_m_s = (truth.speed_over_ground_m_s * math.sin(course_rad)
                             + (0.0 + sigma_velocity_m_s * z_velocity_east))
        speed_kn = math.hypot(velocity_north_m_s, velocity_east_m_s) / KNOT_M_S
        course_deg = math.degrees(math.atan2(velocity_east_m_s, velocity_north_m_s))
        altitude_m = cfg.altitude_m + (0.0 + cfg.sigma_altitude_m * z_up)
        return [
            sealed(f"{self._gga_head}{time_field},{position},{self._gga_middle}{altitude_m:.1f}"
                   f"{self._gga_tail}".encode("ascii")),
            sealed(f"{self._rmc_head}{time_field},A,{position},{speed_kn:.3f},{angle_field(course_deg)},"
                   f"{date_field}{self._rmc_tail}".encode("ascii")),
            sealed(f"{self._gst_head}{time_field}{self._gst_tail}".encode("ascii"))]

    def _no_fix(self, time_field: str, date_field: str) -> list[bytes]:
        """What a receiver without a fix sends: quality 0 and status V, the position empty (N/S
        and E/W too)."""
        gga = nmea_sentence(self.config.talker, "GGA", [
            time_field, "", "", "", "", "0", "00", "99.99", "", "", "", "", "", ""])
        rmc = nmea_sentence(self.config.talker, "RMC", [
            time_field, "V", "", "", "", "", "", "", date_field, "", "", "N", ""])
        return [gga, rmc]


def _one_field_sentence(talker: str, sentence_type: str, tail: str) -> tuple[bytes, bytes, int]:
    """(b"$TTSSS,", tail, their checksum) of a sentence whose one changing field goes between them:
    its checksum is theirs XOR the field's (the XOR of a few bytes instead of the whole body's)."""
    head = f"{talker}{sentence_type},"
    return f"${head}".encode("ascii"), tail.encode("ascii"), nmea_checksum(f"{head}{tail}".encode("ascii"))


class GyroSim:
    """Gyrocompass: per heading sample THS (mode A), HDT with every hdt_every-th, ROT at its own rate.

    epoch_utc is not used by these sentences (none carries a time); it is taken so both sensors
    are built alike.
    """

    def __init__(self, config: GyroConfig, rng: np.random.Generator, epoch_utc: datetime) -> None:
        self.config = config
        self._noise = _GaussianNoise(rng)
        self._heading_schedule = _Schedule(config.rate_hz)
        self._rot_schedule = _Schedule(config.rot_rate_hz)
        self._outbox = _Outbox()
        self._ths = _one_field_sentence(config.talker, "THS", ",A")
        self._hdt = _one_field_sentence(config.talker, "HDT", ",T")
        self._rot = _one_field_sentence(config.talker, "ROT", ",A")

    def poll(self, truth: Truth) -> list[Sentence]:
        """Sample the truth at any heading or ROT instant reached; return sentences now due."""
        t_s = truth.t_s
        limit_s = t_s + _SCHEDULE_TOLERANCE_S
        if self._heading_schedule.next_s <= limit_s:
            for index, t_sample_s in self._heading_schedule.due(t_s):
                self._outbox.put(t_sample_s + self.config.latency_s, self._heading(truth, t_sample_s, index))
        if self._rot_schedule.next_s <= limit_s:
            for _, t_sample_s in self._rot_schedule.due(t_s):
                self._outbox.put(t_sample_s + self.config.latency_s, self._rate_of_turn(truth, t_sample_s))
        if self._outbox.first_s > limit_s:
            return []
        return self._outbox.take(t_s)

    def _heading(self, truth: Truth, t_sample_s: float, index: int) -> list[bytes]:
        """THS, and HDT with every hdt_every-th sample (k of t_sample_s = k / rate_hz)."""
        cfg = self.config
        if cfg.outages and _in_outage(t_sample_s, cfg.outages):
            return [nmea_sentence(cfg.talker, "THS", ["", "V"])]
        heading = angle_field(truth.psi_deg + self._noise.normal(cfg.sigma_deg)).encode("ascii")
        heading_xor = nmea_checksum(heading)
        head, tail, checksum = self._ths
        ths = head + heading + tail + TAILS[checksum ^ heading_xor]
        if cfg.hdt_every and index % cfg.hdt_every == 0:
            head, tail, checksum = self._hdt
            return [ths, head + heading + tail + TAILS[checksum ^ heading_xor]]
        return [ths]

    def _rate_of_turn(self, truth: Truth, t_sample_s: float) -> list[bytes]:
        cfg = self.config
        if cfg.outages and _in_outage(t_sample_s, cfg.outages):
            return [nmea_sentence(cfg.talker, "ROT", ["", "V"])]
        rate_deg_s = truth.r_deg_s + self._noise.normal(cfg.rot_sigma_deg_s)
        rate = f"{rate_deg_s * 60.0:.2f}".encode("ascii")
        head, tail, checksum = self._rot
        return [head + rate + tail + TAILS[checksum ^ nmea_checksum(rate)]]
