"""Records for identification: CSV and MCAP (written here with the real mcap writer), windows."""
import json

import numpy as np
import pytest
from mcap.writer import Writer

from hil.ident.nomoto import identify_record
from hil.ident.sources import (
    SourceError,
    SteeringLog,
    find_manoeuvre_windows,
    read_csv,
    read_mcap,
    read_record,
)
from sim.nomoto import NomotoFirstOrder, zigzag

MARINER_1 = NomotoFirstOrder(0.1830, 105.64)  # Wysocki eq. (20)
T0_NS = 1_700_000_000_000_000_000


@pytest.fixture(scope="module")
def trial():
    return zigzag(MARINER_1, amplitude_deg=10.0, duration_s=400.0, dt_s=0.2)


def wrap(psi_deg):
    return (np.asarray(psi_deg) + 180.0) % 360.0 - 180.0


def write_mcap(path, topics: dict[str, list[tuple[int, dict]]], encoding: str = "json") -> None:
    """An MCAP log the way the gateway writes it: jsonschema schemas, json messages, ns log times."""
    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start(profile="", library="test")
        for topic, messages in topics.items():
            schema_id = writer.register_schema(name=topic, encoding="jsonschema",
                                               data=json.dumps({"type": "object"}).encode())
            channel = writer.register_channel(topic=topic, message_encoding=encoding, schema_id=schema_id)
            for t_ns, msg in messages:
                writer.add_message(channel, log_time=t_ns, data=json.dumps(msg).encode(), publish_time=t_ns)
        writer.finish()


def trial_topics(trial, rudder_topic="/actuators/state", yaw="gyro", start_psi=170.0, rate=True):
    t_ns = [T0_NS + int(round(t * 1e9)) for t in trial.t_s]
    psi = wrap(trial.psi_deg + start_psi)  # crosses ±180°: the reader must unwrap
    topics = {}
    if rudder_topic == "/actuators/state":
        topics[rudder_topic] = [(n, {"rudder_deg": float(d), "propeller": 230.0})
                                for n, d in zip(t_ns, trial.delta_deg)]
    else:
        topics[rudder_topic] = [(n, {"controller": "trial", "rudder_cmd_deg": float(d), "propeller_cmd": 0.0})
                                for n, d in zip(t_ns, trial.delta_deg)]
    if yaw == "gyro":
        topics["/gyro/heading"] = [(n + 1000, {"heading_deg": float(p),
                                               "rate_of_turn_deg_s": float(r) if rate else None})
                                   for n, p, r in zip(t_ns, psi, trial.r_deg_s)]
    else:
        topics["/estimate"] = [(n + 1000, {"x_m": 0.0, "y_m": 0.0, "psi_deg": float(p), "u_m_s": 7.7,
                                           "v_m_s": 0.0, "r_deg_s": float(r)})
                               for n, p, r in zip(t_ns, psi, trial.r_deg_s)]
    return topics


def test_csv_round_trip_and_unwrap(tmp_path, trial):
    path = tmp_path / "trial.csv"
    rows = ["t,delta_deg,r_deg_s,psi_deg,comment"]
    rows += [f"{t},{d},{r},{p},x" for t, d, r, p in zip(trial.t_s, trial.delta_deg, trial.r_deg_s,
                                                         wrap(trial.psi_deg + 170.0))]
    path.write_text("\n".join(rows) + "\n")
    record = read_record(path)
    assert np.allclose(record.t_s, trial.t_s) and np.allclose(record.delta_deg, trial.delta_deg)
    assert np.allclose(record.psi_deg - record.psi_deg[0], trial.psi_deg - trial.psi_deg[0], atol=1e-9)
    result = identify_record(record.t_s, record.delta_deg, record.output("psi"), output="psi")
    assert result.K == pytest.approx(0.1830, rel=1e-3)


def test_csv_with_only_heading(tmp_path, trial):
    path = tmp_path / "psi.csv"
    path.write_text("t,delta_deg,psi_deg\n" + "\n".join(
        f"{t},{d},{p}" for t, d, p in zip(trial.t_s, trial.delta_deg, trial.psi_deg)))
    record = read_csv(path)
    assert record.r_deg_s is None
    with pytest.raises(SourceError, match="no yaw rate"):
        record.output("r")


@pytest.mark.parametrize("text,message", [
    ("time,delta_deg,r_deg_s\n0,1,2\n", "missing t"),
    ("t,delta_deg\n0,1\n", "must name t, delta_deg and r_deg_s and/or psi_deg"),
    ("t,delta_deg,r_deg_s\n" + "".join(f"{i},1,2\n" for i in range(9)) + "9,nan,2\n", "NaN"),
    ("t,delta_deg,r_deg_s\n0,1,abc\n", "'abc' is not a number"),
    ("t,delta_deg,r_deg_s\n0,1\n", "2 fields"),
    ("", "empty file"),
    ("t,delta_deg,r_deg_s\n" + "".join(f"{i},1,2\n" for i in list(range(10)) + [30, 31]), "gap of 21 s"),
])
def test_csv_errors_are_clear(tmp_path, text, message):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(SourceError, match=message):
        read_csv(path)


def test_mcap_prefers_actuator_state_and_unwraps(tmp_path, trial):
    topics = trial_topics(trial)
    # a /control stream that disagrees: the measured rudder must win
    topics["/control"] = [(n, {"controller": "x", "rudder_cmd_deg": 99.0, "propeller_cmd": 0.0})
                          for n, _ in topics["/actuators/state"]]
    path = tmp_path / "log.mcap"
    write_mcap(path, topics)
    record = read_record(path)
    assert record.rudder_source == "/actuators/state.rudder_deg"
    assert np.max(np.abs(record.delta_deg)) <= 10.0 + 1e-9
    assert np.allclose(np.diff(record.psi_deg), np.diff(trial.psi_deg)[: len(record.t_s) - 1], atol=1e-6)
    result = identify_record(record.t_s, record.delta_deg, record.output("r"))
    assert result.K == pytest.approx(0.1830, rel=2e-3) and result.T == pytest.approx(105.64, rel=2e-3)


def test_mcap_falls_back_to_control_and_reads_estimate(tmp_path, trial):
    path = tmp_path / "log.mcap"
    write_mcap(path, trial_topics(trial, rudder_topic="/control", yaw="estimate"))
    with pytest.raises(SourceError, match="no /gyro/heading"):
        read_mcap(path, heading="gyro")
    record = read_mcap(path, heading="estimate")
    assert record.rudder_source == "/control.rudder_cmd_deg"
    assert record.r_deg_s is not None and record.t_s[0] == pytest.approx(1e-6)


def test_mcap_null_rate_of_turn_leaves_heading_only(tmp_path, trial):
    path = tmp_path / "log.mcap"
    write_mcap(path, trial_topics(trial, rate=False))
    record = read_mcap(path)
    assert record.r_deg_s is None and record.psi_deg is not None


def test_mcap_missing_rudder_topic(tmp_path, trial):
    topics = trial_topics(trial)
    del topics["/actuators/state"]
    path = tmp_path / "log.mcap"
    write_mcap(path, topics)
    with pytest.raises(SourceError, match="neither /actuators/state nor /control"):
        read_mcap(path)


def test_mcap_missing_field_and_nan(tmp_path, trial):
    topics = trial_topics(trial)
    topics["/actuators/state"][5] = (topics["/actuators/state"][5][0], {"propeller": 1.0})
    path = tmp_path / "log.mcap"
    write_mcap(path, topics)
    with pytest.raises(SourceError, match="message 5 has no field 'rudder_deg'"):
        read_mcap(path)
    topics = trial_topics(trial)
    n, msg = topics["/gyro/heading"][50]
    topics["/gyro/heading"][50] = (n, {**msg, "heading_deg": float("nan")})
    write_mcap(path, topics)
    with pytest.raises(SourceError, match="heading_deg has NaN at t = 10"):
        read_mcap(path)


def test_mcap_gap_is_reported(tmp_path, trial):
    topics = trial_topics(trial)
    topics["/gyro/heading"] = [m for m in topics["/gyro/heading"]
                               if not T0_NS + 100e9 < m[0] < T0_NS + 130e9]
    path = tmp_path / "log.mcap"
    write_mcap(path, topics)
    with pytest.raises(SourceError, match="gap of 30.2 s"):
        read_mcap(path)
    assert read_mcap(path, allow_gaps=True).t_s.size < trial.t_s.size


def test_mcap_foreign_encoding(tmp_path, trial):
    path = tmp_path / "log.mcap"
    write_mcap(path, trial_topics(trial), encoding="cdr")
    with pytest.raises(SourceError, match="not JSON-encoded"):
        read_mcap(path)


def test_truncated_and_foreign_files(tmp_path, trial):
    good = tmp_path / "log.mcap"
    write_mcap(good, trial_topics(trial))
    data = good.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(SourceError, match=r"truncated MCAP log .*`hil log recover "):
        read_record(cut)  # the one message every command gives a cut log (hil.log.mcaplog)
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"\x89MCAP0\r\n" + bytes(range(256)) * 4)
    # the magic and no footer: as a cut log (recover then finds no complete record)
    with pytest.raises(SourceError, match="truncated MCAP log"):
        read_record(junk)
    binary = tmp_path / "image.png"
    binary.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(256)))
    with pytest.raises(SourceError):
        read_record(binary)
    with pytest.raises(SourceError, match="cannot read"):
        read_record(tmp_path / "absent.mcap")


def test_find_manoeuvre_windows():
    t = np.arange(0.0, 2000.0, 0.5)
    delta = 0.5 * np.ones_like(t)  # neutral rudder 0.5°
    delta[(t > 200) & (t < 400)] = 10.0
    delta[(t > 430) & (t < 500)] = -10.0  # merges with the first (30 s apart)
    delta[(t > 1200) & (t < 1300)] = 15.0
    delta[(t > 1700) & (t < 1702)] = 8.0  # a blip: 82 s once widened, under the minimum
    rng = np.random.default_rng(0)
    record = SteeringLog(t, delta + 0.2 * rng.standard_normal(t.size), None, None, "synthetic")
    windows = find_manoeuvre_windows(record, settle_s=60.0, lead_s=20.0, min_duration_s=90.0)
    assert len(windows) == 2
    (a0, a1), (b0, b1) = windows
    assert a0 == pytest.approx(180.0, abs=2.0) and a1 == pytest.approx(560.0, abs=2.0)
    assert b0 == pytest.approx(1180.0, abs=2.0) and b1 == pytest.approx(1360.0, abs=2.0)
    assert find_manoeuvre_windows(SteeringLog(t, np.zeros_like(t), None, None, "idle")) == []
