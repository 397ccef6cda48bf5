"""What a viewer gets: the logs of `hil sim`, `hil run --sim` and `hil trial` as the viewers' readers
take them, and the live view of a `hil run --sim` over the Foxglove WebSocket protocol, watched by a
real protocol client (tests/live_client.py) and by one that stalls.

One `hil run --sim --live PORT --duration 30` subprocess sails a short leg (the session's, shared
with tests/test_boat.py: tests/shared_sail.py); the clients connect while it runs. Rates are
compared with the run's own log (what arrived live over the time a client was subscribed, against
what the log holds for that time), loosely: no wall-clock assertion.
"""
from __future__ import annotations

import json
import socket
import time
from collections import Counter
from pathlib import Path

import jsonschema
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from hil.log.contract import LOCATION_FIX
from live_client import LiveClient
from log_conformance import log_problems
from shared_sail import SAIL_SECONDS, STREAMED
from support import hil_popen, wait_until


@pytest.fixture(scope="module")
def live_sail(short_leg_sail):
    """The session's run (tests/shared_sail.py): its log, its summary, what the reading client
    received, its live port."""
    summary = short_leg_sail.summary()
    return {"log": short_leg_sail.log, "summary": summary, "received": short_leg_sail.received(),
            "port": short_leg_sail.port}


def log_messages(path: Path) -> dict[str, list[tuple[int, bytes]]]:
    out: dict[str, list[tuple[int, bytes]]] = {}
    with open(path, "rb") as stream:
        for _schema, channel, message in make_reader(stream).iter_messages():
            out.setdefault(channel.topic, []).append((message.log_time, message.data))
    return out


@pytest.mark.realtime
def test_live_client_sees_every_channel_of_the_log_at_its_rate(live_sail):
    received, logged = live_sail["received"], log_messages(live_sail["log"])
    advertised = {channel.topic: channel for channel in received.channels.values()}
    assert set(logged) <= set(advertised), set(logged) - set(advertised)
    assert STREAMED | {"/route"} <= set(logged)
    for topic, rows in logged.items():
        channel = advertised[topic]
        assert channel.encoding == "json" and channel.schema_encoding == "jsonschema"
        validator = jsonschema.Draft202012Validator(channel.schema)
        live = received.messages[topic]
        for _t, _arrived, payload in live:
            validator.validate(json.loads(payload))
        # the live messages are the log's, byte for byte
        assert {(t, p) for t, _a, p in live} <= set(rows), topic
        if topic == "/route":
            assert live, "the route is sent again to a viewer that subscribes after it was written"
            continue
        times = [t for t, _ in rows]
        if len(times) < 20:
            continue  # events: too few to speak of a rate
        assert live, (f"{topic}: none of its {len(times)} messages arrived live; the server said "
                      f"{received.statuses}, resubscribed {received.resubscribed}")
        # over the time the client was subscribed, it got (nearly) all the log has
        first, last = min(t for t, _a, _p in live), max(t for t, _a, _p in live)
        in_window = sum(first <= t <= last for t in times)
        span_s = (last - first) * 1e-9
        assert span_s > SAIL_SECONDS / 2, (topic, span_s)
        assert len(live) >= 0.95 * in_window, (topic, len(live), in_window)


@pytest.mark.realtime
def test_channels_advertised_while_a_viewer_is_connected_all_reach_it(tmp_path):
    """Topics first written while a client is connected (as the run's /mavlink/<dir>/<TYPE>
    channels are): every one is advertised and its messages arrive. foxglove-sdk 0.30 sends a new
    channel's advertisement before it enters the client's channel table, so a subscription that
    comes back within that moment is refused ("Unknown channel ID"); the client subscribes again
    on that refusal (tests/live_client.py), and every refusal must name a channel it advertised."""
    from hil.log.live import LiveServer

    server = LiveServer("127.0.0.1", 0, topics=())
    try:
        client = LiveClient(f"ws://127.0.0.1:{server.port}")
        client.wait_for_messages(set(), 30.0)
        topics = [f"/mavlink/in/TYPE_{k}" for k in range(200)]
        for k, topic in enumerate(topics):
            server.write(topic, k, {"k": k})        # advertised now, while the client listens
        wait_until(lambda: len(client.received.channels) >= len(topics), "every channel advertised",
                   60.0)
        # the client subscribes to each as it is advertised; then every topic gets messages
        # until each has arrived (a bounded wait, not a rate)
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and not all(client.received.messages.get(t) for t in topics):
            for k, topic in enumerate(topics):
                server.write(topic, 1_000 + k, {"k": k})
            time.sleep(0.1)
        received = client.close()
    finally:
        server.close()
    assert {c.topic for c in received.channels.values()} == set(topics)
    empty = [t for t in topics if not received.messages.get(t)]
    assert not empty, (empty, received.statuses)
    advertised_ids = {str(channel_id) for channel_id in received.channels}
    for status in received.statuses:
        assert status["message"].startswith("Unknown channel ID: "), status
        assert status["message"].rsplit(" ", 1)[1] in advertised_ids, status


@pytest.mark.realtime
def test_a_stalled_viewer_never_delays_the_loop(live_sail):
    loop = live_sail["summary"]["loop"]
    assert live_sail["summary"]["live"]["port"] == live_sail["port"]
    assert loop["dropped_records"] == 0  # the writer thread that serves the live view kept up
    assert len(log_messages(live_sail["log"])["/loop"]) == loop["ticks"]
    assert loop["ticks"] >= 0.95 * SAIL_SECONDS * 10


def test_live_port_taken_is_one_line_and_status_2(tmp_path):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        process = hil_popen("sim", "--duration", "5", "--no-plots", "--log",
                            str(tmp_path / "x.mcap"), "--live", f"127.0.0.1:{port}", cwd=tmp_path)
        out, err = process.communicate(timeout=120)
    assert process.returncode == 2
    assert err.count("\n") == 1 and f"127.0.0.1:{port}" in err and "Traceback" not in err


@pytest.mark.parametrize("bad", ["host:", "host:port", "99999"])
def test_bad_live_address_is_a_usage_error(tmp_path, bad):
    process = hil_popen("sim", "--live", bad, cwd=tmp_path)
    _out, err = process.communicate(timeout=60)
    assert process.returncode == 2 and err.count("\n") == 1 and "--live" in err


# --- the logs, as the viewers' readers take them ---------------------------------------------

def assert_viewer_readable(path: Path) -> Counter:
    problems, counts = log_problems(path)
    assert not problems, "\n".join(problems)
    return counts


@pytest.mark.realtime
def test_hil_run_sim_log_is_viewer_readable(live_sail):
    counts = assert_viewer_readable(live_sail["log"])
    assert counts["/mavlink/in/SERVO_OUTPUT_RAW"] > 0 and counts["/estimate/pose"] > 0
    truth = Path(live_sail["summary"]["truth_log"])
    assert assert_viewer_readable(truth)["/sim/truth/pose"] > 0


def test_hil_sim_log_is_viewer_readable(tmp_path):
    log = tmp_path / "sim.mcap"
    process = hil_popen("sim", "--duration", "150", "--no-plots", "--json", "--log", str(log),
                        cwd=tmp_path)
    _out, err = process.communicate(timeout=300)
    assert process.returncode == 0, err
    counts = assert_viewer_readable(log)
    for topic in ("/dgps/fix", "/estimate/fix", "/estimate/pose", "/sim/truth/pose", "/route",
                  "/gyro/heading", "/events"):
        assert counts[topic] > 0, topic


def test_hil_trial_log_is_viewer_readable(tmp_path):
    log = tmp_path / "trial.mcap"
    process = hil_popen("trial", "zigzag", "--duration", "60", "--json", "--log", str(log),
                        cwd=tmp_path)
    _out, err = process.communicate(timeout=300)
    assert process.returncode == 0, err
    assert assert_viewer_readable(log)["/estimate/pose"] > 0


def test_the_checks_find_what_viewers_refuse(tmp_path):
    """A log with the faults the issue found: each is reported."""
    path = tmp_path / "bad.mcap"
    with open(path, "wb") as stream:
        writer = Writer(stream)
        writer.start()
        heading = json.dumps({"title": "hil.Heading", "type": "object",
                              "properties": {"rate_of_turn_deg_s": {"type": ["number", "null"]}}})
        cut = dict(LOCATION_FIX, required=[])
        ids = [writer.register_schema(name, "jsonschema", data.encode())
               for name, data in (("hil.Heading", heading), ("hil.Heading", heading),
                                  ("foxglove.LocationFix", json.dumps(cut)))]
        channels = [writer.register_channel(topic, "json", schema_id)
                    for topic, schema_id in (("/gyro/heading", ids[0]), ("/other", ids[1]),
                                             ("/dgps/fix", ids[2]))]
        writer.add_message(channels[0], 1, b'{"rate_of_turn_deg_s": NaN}', 1)
        writer.add_message(channels[2], 2, b'{"latitude": "north"}', 2)
        writer.finish()
    problems, _ = log_problems(path)
    text = "\n".join(problems)
    assert "written twice" in text
    assert "type ['number', 'null']" in text
    assert "not the published foxglove schema" in text
    assert "NaN is not JSON" in text
    assert "/dgps/fix at 2" in text
