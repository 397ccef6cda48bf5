"""`hil log info`: counts, rates, duration and gaps against what a lockstep run is known to hold."""
from __future__ import annotations

import io
import json
from collections import Counter
from pathlib import Path

import pytest
from mcap.writer import Writer

from hil import __version__
from hil.config.mission import bundled_mission_path, load_mission
from hil.log.loginfo import ProgressBar, log_info
from hil.log.mcaplog import LogError, read_messages
from hil.run.lockstep import run_lockstep
from support import hil

DURATION_S = 60.0
OUTAGE_S = (30.0, 40.0)  # a DGPS outage [start, end) of sample time, s


@pytest.fixture(scope="module")
def log_with_outage(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("loginfo")
    mission_path = out / "outage.toml"
    mission_path.write_text(bundled_mission_path().read_text()
                            + f"\n[sim.dgps]\noutages = [[{OUTAGE_S[0]}, {OUTAGE_S[1]}]]\n")
    return run_lockstep(load_mission(mission_path), out / "outage.mcap", duration_s=DURATION_S).log_path


def test_counts_rates_duration_and_the_dgps_gap(log_with_outage):
    info = log_info(log_with_outage)
    topics = {t.topic: t for t in info.topics}
    counts = Counter(topic for topic, _, _ in read_messages(log_with_outage))
    assert {name: t.count for name, t in topics.items()} == dict(counts)
    assert info.messages == sum(counts.values())
    assert info.duration_s == pytest.approx(DURATION_S, abs=1e-9)
    assert info.gateway_log and info.mission["name"] == "silm-3leg"
    assert info.software["version"] == __version__ and info.run["mode"] == "sim"
    assert topics["/control"].rate_hz == pytest.approx(10.0, rel=1e-6)
    assert topics["/control"].gaps_total == 0
    # 2 Hz fixes, none accepted while the receiver has no fix: one gap of the outage's length
    fixes = topics["/dgps/fix"]
    assert fixes.median_interval_s == pytest.approx(0.5)
    assert fixes.gaps_total == 1
    gap = fixes.gaps[0]
    assert gap["start_s"] == pytest.approx(OUTAGE_S[0] - 0.5 + 0.1, abs=0.05)   # last fix + latency
    assert gap["duration_s"] == pytest.approx(OUTAGE_S[1] - OUTAGE_S[0] + 0.5, abs=0.05)
    # the receiver kept talking (GGA without a fix): no gap in the raw sentences
    assert topics["/dgps/nmea"].gaps_total == 0
    assert topics["/events"].gaps == []


def test_cli_text_and_json(log_with_outage, tmp_path):
    done = hil("log", "info", str(log_with_outage), "--json", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    data = json.loads(done.stdout)
    assert data["gateway_log"] and "toml" not in data["mission"]
    assert {t["topic"] for t in data["topics"]} >= {"/control", "/dgps/nmea", "/gyro/nmea", "/sim/truth"}
    text = hil("log", "info", str(log_with_outage), cwd=tmp_path)
    assert "mission silm-3leg" in text.stdout and f"bluelady-hil {__version__}" in text.stdout
    assert "gap: /dgps/fix silent for 10.5" in text.stdout
    assert text.stderr == ""  # no progress bar when stderr is not a terminal


def test_foreign_mcap_is_described_and_truncated_refused(log_with_outage, tmp_path):
    foreign = tmp_path / "foreign.mcap"
    with open(foreign, "wb") as stream:
        writer = Writer(stream)
        writer.start(profile="ros2", library="someone else")
        channel = writer.register_channel("/imu", "cdr", writer.register_schema("Imu", "ros2msg", b""))
        for k in range(20):
            writer.add_message(channel, log_time=k * 50_000_000, data=b"\x00" * 8, publish_time=0)
        writer.finish()
    info = log_info(foreign)
    assert not info.gateway_log and [(t.topic, t.count) for t in info.topics] == [("/imu", 20)]
    assert info.topics[0].rate_hz == pytest.approx(20.0)
    data = log_with_outage.read_bytes()
    half = tmp_path / "half.mcap"
    half.write_bytes(data[: len(data) // 2])
    with pytest.raises(LogError, match="truncated MCAP log"):
        log_info(half)
    (tmp_path / "text.mcap").write_text("hello")
    for path, fragment in ((half, "truncated MCAP log"), (tmp_path / "text.mcap", "not an MCAP file"),
                           (tmp_path / "none.mcap", "no such file")):
        done = hil("log", "info", str(path), cwd=tmp_path)
        assert done.returncode == 2 and fragment in done.stderr
        assert len(done.stderr.strip().splitlines()) == 1 and "Traceback" not in done.stderr


def test_progress_bar():
    stream = io.StringIO()
    with ProgressBar("scan", stream=stream, force=True, min_interval_s=0.0) as bar:
        bar(0, 4)
        bar(2, 4)
        bar(4, 4)
    text = stream.getvalue()
    assert "  0.0 %" in text and " 50.0 %" in text and "100.0 %" in text
    assert "[###############...............]" in text and text.endswith("\n")
    quiet = io.StringIO()  # not a terminal: nothing drawn
    bar = ProgressBar("scan", stream=quiet)
    bar(1, 2)
    bar.close()
    assert quiet.getvalue() == ""
