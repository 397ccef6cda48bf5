"""End to end in lockstep: the bundled route sailed by the nonlinear simulated Blue Lady with each
controller, logged to MCAP and read back with the mcap library."""
from __future__ import annotations

import dataclasses
import json
from collections import Counter

import numpy as np
import pytest
from mcap.reader import make_reader

from hil.config.mission import InitialState, load_mission
from hil.core.guidance import Route
from hil.log.contract import SCHEMAS
from hil.log.mcaplog import read_messages
from hil.report.run_report import load_run, summarize
from hil.run.lockstep import run_lockstep

# every topic of the contract but the MAVLink traffic, which only a run over real transports has,
# and the firmware's estimate, which only a run with the firmware in the loop has
CONTRACT_TOPICS = set(SCHEMAS) - {"/mavlink/in", "/mavlink/out", "/firmware/estimate"}


@pytest.mark.parametrize("controller", ["lqg", "pdpi"])
def test_default_mission_completes_every_leg(default_runs, controller):
    summary = summarize(load_run(default_runs[controller]))
    assert summary["controller"] == controller
    assert summary["legs_total"] == 3
    assert summary["legs_completed"] == 3
    assert summary["finished"]
    # the nonlinear closed loop stays near the track: Table 7's lake figures are 3.8-4.0 m
    assert summary["indices"]["e_yE"] < 8.0
    assert 0.0 < summary["indices"]["delta_E"] < 35.0


@pytest.mark.parametrize("controller", ["lqg", "pdpi"])
def test_nonlinear_closed_loop_converges_to_the_track(tmp_path, controller):
    """Stability on the nonlinear plant: started 20 m to starboard of a long leg, the boat is brought
    onto the track and kept there within the sensor noise (the slowest closed-loop pole of the
    brief, -0.0033 1/s, is a 300 s time constant)."""
    mission = load_mission().with_controller(controller)
    mission = dataclasses.replace(
        mission, route=Route(waypoints_m=((0.0, 0.0), (2000.0, 0.0)), acceptance_radii_m=(30.0, 30.0),
                             leg_speeds_m_s=(0.8,)),
        sim=dataclasses.replace(mission.sim, initial=InitialState(0.0, 20.0, 0.0, 0.8)))
    guidance = load_run(run_lockstep(mission, tmp_path / "c.mcap", duration_s=1400.0).log_path
                        ).topic("/guidance")
    early = guidance["t_s"] < 10.0
    late = guidance["t_s"] > 1200.0
    assert np.mean(guidance["cross_track_m"][early]) == pytest.approx(20.0, abs=1.0)
    assert np.mean(np.abs(guidance["cross_track_m"][late])) < 1.5


def test_log_holds_every_contract_topic_at_its_rate(default_runs):
    path = default_runs["lqg"]
    counts: Counter[str] = Counter()
    first, last = {}, {}
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        for schema, channel, message in reader.iter_messages():
            assert channel.message_encoding == "json" and schema.encoding == "jsonschema"
            body = json.loads(message.data)
            required = json.loads(schema.data).get("required", [])
            assert set(required) <= set(body), (channel.topic, body)
            counts[channel.topic] += 1
            first.setdefault(channel.topic, message.log_time)
            last[channel.topic] = message.log_time
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    assert CONTRACT_TOPICS <= set(counts), CONTRACT_TOPICS - set(counts)
    assert summary.statistics.message_count == sum(counts.values())
    duration_s = (last["/control"] - first["/control"]) * 1e-9
    rate = {topic: (counts[topic] - 1) / duration_s for topic in counts}
    for topic in ("/control", "/loop", "/actuators/state", "/sim/truth"):
        assert rate[topic] == pytest.approx(10.0, rel=0.01), topic
    mission = load_mission()
    assert rate["/dgps/fix"] == pytest.approx(mission.sim.dgps.rate_hz, rel=0.02)
    assert rate["/dgps/nmea"] == pytest.approx(3 * mission.sim.dgps.rate_hz, rel=0.02)
    assert rate["/gyro/heading"] == pytest.approx(mission.sim.gyro.rate_hz, rel=0.02)
    assert metadata["mission"]["name"] == "silm-3leg"
    assert "[[route.waypoint]]" in metadata["mission"]["toml"]
    assert metadata["software"]["version"]


def test_log_times_match_the_sentences_utc(default_runs):
    """log_time is when the value was produced: a GGA logged at t carries the UTC of t - latency."""
    from drivers.nmea import NmeaDecoder
    mission = load_mission()
    decoder = NmeaDecoder()
    with open(default_runs["lqg"], "rb") as stream:
        for _, _channel, message in make_reader(stream).iter_messages(topics=["/dgps/nmea"]):
            decoded = decoder.decode(json.loads(message.data)["sentence"].encode(), 0.0)
            if decoded.talker_sentence.endswith("GGA"):
                utc_s = (message.log_time // 1_000_000_000) % 86400 + (message.log_time % 10**9) * 1e-9
                lag = utc_s - decoded.sample.utc_s
                assert lag == pytest.approx(mission.sim.dgps.latency_s, abs=0.011)
                break


def test_estimates_follow_the_truth(default_runs):
    run = load_run(default_runs["lqg"])
    estimate, truth = run.topic("/estimate"), run.topic("/sim/truth")
    idx = np.searchsorted(truth["t_s"], estimate["t_s"] - 1e-6)
    position_error = np.hypot(estimate["x_m"] - truth["x_m"][idx], estimate["y_m"] - truth["y_m"][idx])
    assert np.median(position_error) < 0.5
    assert np.median(np.abs(estimate["u_m_s"] - truth["u_m_s"][idx])) < 0.05
    assert np.median(np.abs(estimate["r_deg_s"] - truth["r_deg_s"][idx])) < 0.1


def test_same_seed_same_log_different_seed_different_noise(tmp_path):
    mission = load_mission()
    a = run_lockstep(mission, tmp_path / "a.mcap", duration_s=30.0)
    b = run_lockstep(mission, tmp_path / "b.mcap", duration_s=30.0)

    def sentences(path):
        with open(path, "rb") as stream:
            return [m.data for _, _, m in make_reader(stream).iter_messages(topics=["/dgps/nmea"])]
    assert sentences(a.log_path) == sentences(b.log_path)
    other = dataclasses.replace(mission, sim=dataclasses.replace(mission.sim, seed=2))
    c = run_lockstep(other, tmp_path / "c.mcap", duration_s=30.0)
    assert sentences(c.log_path) != sentences(a.log_path)


def test_sentence_filter_drops_delays_and_moves_sentences_between_ports(tmp_path):
    """The wire between sensors and gateway (SentenceFilter): gyro THS dropped, DGPS GGA delayed by
    0.5 s, and each RMC also sent on the gyro port; the log shows each as it reached the gateway."""
    def wire(sentence):
        t_s, source, line = sentence
        if source == "gyro" and b"THS" in line[:7]:
            return []
        if source == "dgps" and b"GGA" in line[:7]:
            return [(t_s + 0.5, source, line)]
        if source == "dgps" and b"RMC" in line[:7]:
            return [sentence, (t_s, "gyro", line)]
        return [sentence]

    plain = run_lockstep(load_mission(), tmp_path / "plain.mcap", duration_s=10.0)
    wired = run_lockstep(load_mission(), tmp_path / "wired.mcap", duration_s=10.0, sentence_filter=wire)

    def sentences(path):
        found = []
        with open(path, "rb") as stream:
            for _schema, channel, message in make_reader(stream).iter_messages(
                    topics=["/dgps/nmea", "/gyro/nmea"]):
                found.append((channel.topic, message.log_time, json.loads(message.data)["sentence"][3:6]))
        return found

    before, after = sentences(plain.log_path), sentences(wired.log_path)
    assert any(kind == "THS" for topic, _, kind in before if topic == "/gyro/nmea")
    assert not any(kind == "THS" for topic, _, kind in after)
    gga_before = [t for topic, t, kind in before if kind == "GGA"]
    gga_after = [t for topic, t, kind in after if kind == "GGA"]
    assert gga_after == [t + 500_000_000 for t in gga_before if t + 500_000_000 <= max(gga_before)]
    rmc_on_gyro = [t for topic, t, kind in after if topic == "/gyro/nmea" and kind == "RMC"]
    assert rmc_on_gyro == [t for topic, t, kind in before if kind == "RMC"]


def test_the_demo_raises_no_alarm(default_runs):
    """Issue 22: the README's demo (`hil sim`, the bundled route under the default controller)
    raises no alarm from its start to its last waypoint."""
    names = [m["name"] for _, _, m in read_messages(default_runs["lqg"], ["/events"])]
    assert not [n for n in names if n.startswith("alarm.")], names
