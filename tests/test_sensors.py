"""Simulated DGPS and gyrocompass: real NMEA out, truth back through the decoder within the noise."""
from __future__ import annotations

import math
from datetime import UTC, datetime

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pynmeagps import NMEAMessage, NMEAReader
from pynmeagps.nmeatypes_core import GET, VALCKSUM, VALMSGID

from drivers.nmea import NmeaDecoder
from hil.base.frames import LocalFrame, wrap_deg
from hil.base.samples import CourseSpeed, Heading, PositionFix, PositionSigma, RateOfTurn
from sim.nmea_text import nmea_sentence, on_dmm_grid, position_text
from sim.sensors import DgpsConfig, DgpsSim, GyroConfig, GyroSim, _GaussianNoise
from sim.truth import Truth

# Lake Silm, near 53.6° N, 19.6° E (brief §1: where Blue Lady sails)
LAKE_SILM = (53.6, 19.6)
EPOCH = datetime(2016, 6, 1, 10, 0, 0, tzinfo=UTC)
EPOCH_UTC_S = 10 * 3600.0  # seconds since midnight of EPOCH
TRIAL_SPEED_M_S = 0.8  # Tomera 2016, experiments at 0.8 m/s
KNOT_M_S = 1852.0 / 3600.0


def truth_at(t_s: float) -> Truth:
    """A kinematically consistent true state: 0.8 m/s along a slow starboard turn through north.

    Heading 350° + 0.5 °/s · t, so it crosses 360/0 after 20 s (exercises the wrap); the boat
    moves along its heading (no drift), position integrated in closed form.
    """
    rate_deg_s = 0.5
    psi0_deg = 350.0
    psi_deg = psi0_deg + rate_deg_s * t_s
    rate_rad_s = math.radians(rate_deg_s)
    psi0, psi = math.radians(psi0_deg), math.radians(psi_deg)
    north_m = 20.0 + TRIAL_SPEED_M_S / rate_rad_s * (math.sin(psi) - math.sin(psi0))
    east_m = -15.0 - TRIAL_SPEED_M_S / rate_rad_s * (math.cos(psi) - math.cos(psi0))
    return Truth(t_s=t_s, north_m=north_m, east_m=east_m, psi_deg=wrap_deg(psi_deg),
                 u_m_s=TRIAL_SPEED_M_S, v_m_s=0.0, r_deg_s=rate_deg_s,
                 speed_over_ground_m_s=TRIAL_SPEED_M_S, course_over_ground_deg=wrap_deg(psi_deg),
                 rudder_deg=-5.0, propeller=318.4)


def run(sensor: DgpsSim | GyroSim, duration_s: float, step_s: float,
        start_s: float = 0.0) -> list[tuple[float, float, bytes]]:
    """Poll like the plant loop does; (poll time, t_emit_s, sentence) for every sentence."""
    out = []
    for k in range(int(round((duration_s - start_s) / step_s)) + 1):
        t_s = start_s + k * step_s
        out.extend((t_s, t_emit, sentence) for t_emit, sentence in sensor.poll(truth_at(t_s)))
    return out


def dgps(seed: int = 7, **settings) -> DgpsSim:
    return DgpsSim(DgpsConfig(**settings), LocalFrame(*LAKE_SILM), np.random.default_rng(seed), EPOCH)


def gyro(seed: int = 11, **settings) -> GyroSim:
    return GyroSim(GyroConfig(**settings), np.random.default_rng(seed), EPOCH)


def hand_checksum_ok(sentence: bytes) -> bool:
    """Independent of both pynmeagps and drivers.nmea: XOR between '$' and '*', two upper hex."""
    body, star, tail = sentence.rstrip(b"\r\n")[1:].partition(b"*")
    xor = 0
    for byte in body:
        xor ^= byte
    return star == b"*" and tail == f"{xor:02X}".encode()


def sample_time_s(utc_s: float) -> float:
    return utc_s - EPOCH_UTC_S


# --- DGPS -------------------------------------------------------------------------------------

def test_dgps_round_trip_recovers_truth_within_noise():
    sim = dgps()
    frame = LocalFrame(*LAKE_SILM)
    decoder = NmeaDecoder()
    north_err, east_err, speed_err, course_err, sigmas = [], [], [], [], []
    for _, t_emit, sentence in run(sim, duration_s=250.0, step_s=0.05):
        sample = decoder.decode(sentence, t_emit).sample
        if isinstance(sample, PositionFix):
            truth = truth_at(sample_time_s(sample.utc_s))
            north_m, east_m = frame.to_local(sample.lat_deg, sample.lon_deg)
            north_err.append(north_m - truth.north_m)
            east_err.append(east_m - truth.east_m)
            assert sample.quality == 2 and sample.num_satellites == 9 and sample.hdop == 0.9
        elif isinstance(sample, CourseSpeed):
            truth = truth_at(sample_time_s(sample.utc_s))
            speed_err.append(sample.speed_over_ground_m_s - truth.speed_over_ground_m_s)
            course_err.append(wrap_deg(sample.course_over_ground_deg - truth.course_over_ground_deg))
        elif isinstance(sample, PositionSigma):
            sigmas.append((sample.sigma_lat_m, sample.sigma_lon_m))
    assert decoder.rejected == 0
    n = len(north_err)
    assert n == len(speed_err) == len(sigmas) == 500  # 2 Hz over 250 s (the fix at 250 s is not yet due)
    for err in (north_err, east_err):
        # mean within 4 standard errors of 0; σ within 12 % (its standard error is 1/√(2n) = 3.2 %)
        assert abs(np.mean(err)) < 4 * 0.5 / math.sqrt(n)
        assert np.std(err, ddof=1) == pytest.approx(0.5, rel=0.12)
    assert np.corrcoef(north_err, east_err)[0, 1] == pytest.approx(0.0, abs=4 / math.sqrt(n))
    assert set(sigmas) == {(0.5, 0.5)}  # GST reports the σ the simulator used
    # velocity noise 0.05 m/s per axis: SOG σ ≈ 0.05, COG σ ≈ 0.05 / 0.8 rad = 3.6°
    assert abs(np.mean(speed_err)) < 4 * 0.05 / math.sqrt(n) + 0.05 ** 2 / (2 * TRIAL_SPEED_M_S)
    assert np.std(speed_err, ddof=1) == pytest.approx(0.05, rel=0.12)
    assert np.std(course_err, ddof=1) == pytest.approx(math.degrees(0.05 / TRIAL_SPEED_M_S), rel=0.12)


def test_dgps_sigma_setting_is_what_the_noise_and_gst_say():
    sim = dgps(sigma_m=2.0, seed=3)
    frame = LocalFrame(*LAKE_SILM)
    decoder = NmeaDecoder()
    north_err, gst = [], set()
    for _, t_emit, sentence in run(sim, duration_s=150.0, step_s=0.1):
        sample = decoder.decode(sentence, t_emit).sample
        if isinstance(sample, PositionFix):
            north_m, _ = frame.to_local(sample.lat_deg, sample.lon_deg)
            north_err.append(north_m - truth_at(sample_time_s(sample.utc_s)).north_m)
        elif isinstance(sample, PositionSigma):
            gst.add(sample.sigma_lat_m)
    assert np.std(north_err, ddof=1) == pytest.approx(2.0, rel=0.15)
    assert gst == {2.0}


def test_dgps_zero_noise_is_exact_to_the_sentence_resolution():
    sim = dgps(sigma_m=0.0, sigma_velocity_m_s=0.0, sigma_altitude_m=0.0)
    frame = LocalFrame(*LAKE_SILM)
    decoder = NmeaDecoder()
    for _, t_emit, sentence in run(sim, duration_s=30.0, step_s=0.05):
        sample = decoder.decode(sentence, t_emit).sample
        if isinstance(sample, PositionFix):
            truth = truth_at(sample_time_s(sample.utc_s))
            north_m, east_m = frame.to_local(sample.lat_deg, sample.lon_deg)
            # 0.00001' of latitude is 1.85 cm: rounding to it leaves at most ~1 cm
            assert abs(north_m - truth.north_m) < 0.01 and abs(east_m - truth.east_m) < 0.01
        elif isinstance(sample, CourseSpeed):
            truth = truth_at(sample_time_s(sample.utc_s))
            assert sample.speed_over_ground_m_s == pytest.approx(0.8, abs=0.0005 * KNOT_M_S)
            assert wrap_deg(sample.course_over_ground_deg - truth.course_over_ground_deg) == \
                pytest.approx(0.0, abs=0.005)


def test_dgps_rate_latency_and_utc_time():
    sim = dgps(latency_s=0.3)
    decoder = NmeaDecoder()
    step_s = 0.03  # not a divisor of the 0.5 s fix period: sampling happens at the next step
    emitted = run(sim, duration_s=20.0, step_s=step_s)
    kinds = [decoder.decode(s, t).talker_sentence for _, t, s in emitted]
    assert kinds == ["GPGGA", "GPRMC", "GPGST"] * (len(kinds) // 3)
    fix_times = [t_emit for _, t_emit, _ in emitted[::3]]
    # fixes at k / 2 Hz, emitted 0.3 s later; the last one due by 20 s is k = 39 (19.5 s + 0.3 s)
    assert fix_times == pytest.approx([k / 2.0 + 0.3 for k in range(40)], abs=1e-9)
    for poll_t, t_emit, _ in emitted:
        assert t_emit - 1e-9 <= poll_t < t_emit + step_s  # handed over at the first poll after
    # the sentence's UTC is the measurement instant, epoch + k / rate
    utc = [decoder.decode(s, t).sample.utc_s for _, t, s in emitted[::3]]
    assert utc == pytest.approx([EPOCH_UTC_S + k / 2.0 for k in range(40)], abs=1e-9)


def test_dgps_first_poll_late_starts_at_the_next_instant():
    emitted = run(dgps(latency_s=0.0), duration_s=12.0, step_s=0.05, start_s=10.2)
    assert [t for _, t, _ in emitted[::3]] == pytest.approx([10.5, 11.0, 11.5, 12.0])


def test_dgps_rmc_carries_knots_date_and_differential_mode():
    gga, rmc, _ = [s for *_, s in run(dgps(sigma_velocity_m_s=0.0, latency_s=0.0),
                                      duration_s=0.0, step_s=0.1)]
    assert gga.startswith(b"$GPGGA,100000.00,")
    fields = rmc.decode().split("*")[0].split(",")
    assert fields[0] == "$GPRMC" and fields[1] == "100000.00" and fields[2] == "A"
    assert float(fields[7]) == pytest.approx(0.8 / KNOT_M_S, abs=0.001)  # 1.555 kn
    assert fields[8] == "350.00"  # COG in [0, 360), not -10
    assert fields[9] == "010616" and fields[12] == "D"


def test_dgps_outage_sends_quality_zero_and_status_v_that_the_decoder_rejects():
    sim = dgps(outages=((5.0, 8.0),), latency_s=0.0)
    decoder = NmeaDecoder()
    by_time: dict[float, list] = {}
    for _, t_emit, sentence in run(sim, duration_s=12.0, step_s=0.05):
        by_time.setdefault(round(t_emit, 6), []).append((sentence, decoder.decode(sentence, t_emit)))
    for t_s, decoded in by_time.items():
        kinds = [d.talker_sentence for _, d in decoded]
        if 5.0 <= t_s < 8.0:
            assert kinds == ["GPGGA", "GPRMC"]  # no GST without a fix
            gga, rmc = decoded
            assert gga[0].split(b",")[6] == b"0" and gga[1].error == "no fix"
            assert rmc[0].split(b",")[2] == b"V" and rmc[1].error == "no fix"
            assert all(hand_checksum_ok(s) for s, _ in decoded)
        else:
            assert kinds == ["GPGGA", "GPRMC", "GPGST"]
            assert all(d.error is None for _, d in decoded)
    assert decoder.counts["no fix"] == 2 * 6  # fixes at 5.0, 5.5, ... 7.5
    assert decoder.counts["accepted"] == 3 * (25 - 6)


# --- gyrocompass ------------------------------------------------------------------------------

def test_gyro_round_trip_recovers_heading_and_rate_within_noise():
    sim = gyro()
    latency_s = sim.config.latency_s
    decoder = NmeaDecoder()
    heading_err, rot_err, raw_headings = [], [], []
    for _, t_emit, sentence in run(sim, duration_s=60.0, step_s=0.01):
        decoded = decoder.decode(sentence, t_emit)
        truth = truth_at(t_emit - latency_s)
        if isinstance(decoded.sample, Heading):
            if decoded.talker_sentence == "HETHS":
                assert decoded.sample.mode == "A"
                heading_err.append(wrap_deg(decoded.sample.heading_deg - truth.psi_deg))
            raw_headings.append(float(sentence.split(b",")[1].split(b"*")[0]))
        elif isinstance(decoded.sample, RateOfTurn):
            rot_err.append(decoded.sample.rate_of_turn_deg_s - truth.r_deg_s)
    assert decoder.rejected == 0
    n = len(heading_err)
    assert n == 600 and len(rot_err) == 300  # 10 Hz heading, 5 Hz ROT, over 60 s
    assert abs(np.mean(heading_err)) < 4 * 0.1 / math.sqrt(n)
    assert np.std(heading_err, ddof=1) == pytest.approx(0.1, rel=0.12)
    assert abs(np.mean(rot_err)) < 4 * 0.02 / math.sqrt(len(rot_err))
    assert np.std(rot_err, ddof=1) == pytest.approx(0.02, rel=0.15)
    # the truth crosses north at 20 s: the sentences stay in [0, 360), both sides were visited
    assert min(raw_headings) >= 0.0 and max(raw_headings) < 360.0
    assert min(raw_headings) < 5.0 and max(raw_headings) > 355.0


def test_gyro_rates_latency_and_sentence_set():
    sim = gyro(latency_s=0.05, rot_rate_hz=2.0)
    decoder = NmeaDecoder()
    emitted = run(sim, duration_s=10.0, step_s=0.02)
    times: dict[str, list[float]] = {"HEHDT": [], "HETHS": [], "HEROT": []}
    for _, t_emit, sentence in emitted:
        times[decoder.decode(sentence, t_emit).talker_sentence].append(t_emit)
    assert times["HETHS"] == pytest.approx([k / 10.0 + 0.05 for k in range(100)], abs=1e-9)
    # HDT rides along with every hdt_every-th (default 10th) sample: 1 Hz
    assert times["HEHDT"] == pytest.approx([k + 0.05 for k in range(10)], abs=1e-9)
    assert times["HEROT"] == pytest.approx([k / 2.0 + 0.05 for k in range(20)], abs=1e-9)
    assert [t for _, t, _ in emitted] == sorted(t for _, t, _ in emitted)


def test_gyro_rot_sign_is_positive_to_starboard_in_degrees_per_minute():
    sim = gyro(rot_sigma_deg_s=0.0)
    rot = [s for _, _, s in run(sim, duration_s=1.0, step_s=0.1) if s.startswith(b"$HEROT")]
    assert rot[0].startswith(b"$HEROT,30.00,A*")  # truth turns to starboard at 0.5 °/s


def test_gyro_outage_sends_ths_mode_v_and_no_hdt():
    sim = gyro(outages=((2.0, 3.0),), latency_s=0.0)
    decoder = NmeaDecoder()
    for _, t_emit, sentence in run(sim, duration_s=4.0, step_s=0.05):
        decoded = decoder.decode(sentence, t_emit)
        if 2.0 - 1e-9 <= t_emit < 3.0 - 1e-9:
            assert decoded.talker_sentence in ("HETHS", "HEROT")
            assert decoded.error == "invalid"
        else:
            assert decoded.error is None
    assert decoder.counts["invalid"] == 10 + 5


# --- both -------------------------------------------------------------------------------------

def test_same_seed_same_bytes_other_seed_other_bytes():
    for make in (dgps, gyro):
        first = run(make(seed=42), duration_s=30.0, step_s=0.05)
        again = run(make(seed=42), duration_s=30.0, step_s=0.05)
        other = run(make(seed=43), duration_s=30.0, step_s=0.05)
        assert first == again
        assert [s for *_, s in first] != [s for *_, s in other]


def test_block_drawn_noise_is_numpys_normal_bit_for_bit():
    """The sensors' noise (standard normals drawn 256 at a time) is the number, bit for bit and
    sign of zero included, that the per-sample Generator.normal calls it replaced gave: a list of
    three scales (DGPS position and altitude), a size of 2 (DGPS velocity), scalars (gyro), over
    several blocks and with σ = 0 among the scales."""
    sigmas = np.random.default_rng(5).choice([0.0, 1e-300, 0.02, 0.1, 0.5, 1.0, 37.0, 1e300], size=(1000, 4))
    numpy_normal, block_drawn = np.random.default_rng(2016), _GaussianNoise(np.random.default_rng(2016))
    expected, drawn = [], []
    for s_position, s_altitude, s_velocity, s_heading in sigmas.tolist():
        expected.extend(numpy_normal.normal(0.0, [s_position, s_position, s_altitude]).tolist())
        expected.extend(numpy_normal.normal(0.0, s_velocity, 2).tolist())
        expected.append(float(numpy_normal.normal(0.0, s_heading)))
        drawn.extend(block_drawn.normal(sigma) for sigma in
                     (s_position, s_position, s_altitude, s_velocity, s_velocity, s_heading))
    assert len(drawn) > 20 * _GaussianNoise._BLOCK
    assert [x.hex() for x in drawn] == [x.hex() for x in expected]


def test_five_draws_at_once_are_the_stream_in_order_across_blocks():
    """A fix takes its five standard normals in one call (``standard``), the gyro one at a time
    (``normal``): mixed, they hand out the generator's stream in order, over block ends too."""
    stream = np.random.default_rng(99).standard_normal(40 * _GaussianNoise._BLOCK).tolist()
    noise, drawn = _GaussianNoise(np.random.default_rng(99)), []
    while len(drawn) < len(stream) - 10:
        drawn.extend(noise.standard(5))
        drawn.append(noise.normal(1.0) - 0.0)  # 0.0 + 1.0 · z is z (a z of -0.0 comes back 0.0)
    assert [x.hex() for x in drawn] == [abs(x).hex() if x == 0.0 else x.hex() for x in stream[:len(drawn)]]


def test_the_simulators_sentences_are_nmea_sentence_of_their_own_fields():
    """The simulators build each sentence from parts formatted once (their talker, the settings'
    fields) and a checksum folded from the constant parts' and the changing field's: the same
    bytes as nmea_sentence (which pynmeagps checks below) gives for the fields the sentence holds."""
    sentences = [s for *_, s in run(dgps(outages=((3.0, 4.0),), quality=4, talker="GN"),
                                    duration_s=10.0, step_s=0.05)]
    sentences += [s for *_, s in run(gyro(outages=((3.0, 4.0),), hdt_every=3, talker="HC"),
                                     duration_s=10.0, step_s=0.05)]
    assert {s[3:6] for s in sentences} == {b"GGA", b"RMC", b"GST", b"HDT", b"THS", b"ROT"}
    for sentence in sentences:
        header, *fields = sentence[1:].split(b"*")[0].decode().split(",")
        assert nmea_sentence(header[:2], header[2:], fields) == sentence


def test_pynmeagps_and_a_hand_xor_both_accept_every_sentence():
    sentences = [s for *_, s in run(dgps(outages=((3.0, 4.0),)), duration_s=10.0, step_s=0.05)]
    sentences += [s for *_, s in run(gyro(outages=((3.0, 4.0),)), duration_s=10.0, step_s=0.05)]
    assert {s[3:6] for s in sentences} == {b"GGA", b"RMC", b"GST", b"HDT", b"THS", b"ROT"}
    for sentence in sentences:
        assert sentence.endswith(b"\r\n") and len(sentence) <= 82  # NMEA 0183 sentence length
        assert hand_checksum_ok(sentence)
        message = NMEAReader.parse(sentence, validate=VALCKSUM | VALMSGID)  # raises if not
        assert message.identity == sentence[1:6].decode()


@settings(max_examples=300, deadline=None)
@given(lat_deg=st.floats(-90.0, 90.0), lon_deg=st.floats(-180.0, 180.0),
       heading_deg=st.floats(0.0, 359.99), talker=st.sampled_from(["GP", "GN", "HE", "II"]))
def test_sentences_are_the_bytes_pynmeagps_serializes(lat_deg, lon_deg, heading_deg, talker):
    """The simulators format sentences themselves (for speed); pynmeagps's serializer, given the
    same fields in its keyword form, is the oracle, down to the byte and the checksum."""
    lat_deg, lon_deg = on_dmm_grid(lat_deg), on_dmm_grid(lon_deg)
    ours = nmea_sentence(talker, "GGA", ["101502.25", *position_text(lat_deg, lon_deg).split(","), "2",
                                         "09", "0.9", "100.3", "M", "29.0", "M", "1.0", "0000"])
    theirs = NMEAMessage(talker, "GGA", GET, time="101502.25", lat=lat_deg, lon=lon_deg, quality=2,
                         numSV="09", HDOP="0.9", alt="100.3", altUnit="M", sep="29.0",
                         sepUnit="M", diffAge="1.0", diffStation="0000").serialize()
    assert ours == theirs
    heading = f"{heading_deg:.2f}"
    assert nmea_sentence(talker, "THS", [heading, "A"]) == NMEAMessage(
        talker, "THS", GET, headt=heading, mi="A").serialize()
    assert nmea_sentence(talker, "ROT", ["", "V"]) == NMEAMessage(
        talker, "ROT", GET, rot="", valid="V").serialize()


def test_pynmeagps_reads_back_the_fields_we_meant():
    frame = LocalFrame(*LAKE_SILM)
    gga, rmc, gst = [s for *_, s in run(dgps(sigma_m=0.0, sigma_velocity_m_s=0.0,
                                              sigma_altitude_m=0.0, latency_s=0.0),
                                         duration_s=0.0, step_s=0.1)]
    truth = truth_at(0.0)
    lat, lon = frame.to_geodetic(truth.north_m, truth.east_m)
    message = NMEAReader.parse(gga)
    assert (message.lat, message.lon) == pytest.approx((lat, lon), abs=1e-6)
    assert (message.quality, message.numSV, message.HDOP, message.alt) == (2, 9, 0.9, 100.0)
    message = NMEAReader.parse(gst)
    assert (message.stdLat, message.stdLong, message.stdAlt) == (0.0, 0.0, 0.0)
    message = NMEAReader.parse(rmc)
    assert message.spd == pytest.approx(0.8 / KNOT_M_S, abs=1e-3) and message.cog == 350.0


def test_config_rejects_impossible_settings():
    with pytest.raises(ValueError):
        DgpsConfig(rate_hz=0.0)
    with pytest.raises(ValueError):
        DgpsConfig(quality=0)
    with pytest.raises(ValueError):
        DgpsConfig(outages=((5.0, 5.0),))
    with pytest.raises(ValueError):
        DgpsConfig(talker="gp")
    with pytest.raises(ValueError):
        GyroConfig(sigma_deg=-0.1)
    with pytest.raises(ValueError):
        GyroConfig(rot_rate_hz=0.0)
