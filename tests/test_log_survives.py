"""A log that survives (issue 10 part 3): log-time order in the file, chunks of at most 0.5 s,
/sim/truth on the tick, `hil log recover` for a file cut short, and `hil run --sim` killed with
SIGKILL at random moments losing at most one second, never touching earlier logs."""
from __future__ import annotations

import hashlib
import heapq
import json
import random
import signal
import subprocess
import time
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap.records import Message
from mcap.stream_reader import StreamReader
from mcap.writer import Writer

from hil.core.records import Record
from hil.log.mcaplog import CHUNK_S, REORDER_WINDOW_S, WRITER_LIBRARY, LogError, McapLog, read_messages
from hil.log.order import message_order
from hil.log.recover import recover_log
from support import hil, hil_popen, wait_until

EPOCH_NS = 1_700_000_000_000_000_000


def chunk_spans_s(path: Path) -> list[float]:
    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
    return [(c.message_end_time - c.message_start_time) / 1e9 for c in summary.chunk_indexes]


@pytest.fixture(scope="module")
def sim_log(tmp_path_factory) -> Path:
    """Two minutes of the bundled mission in lockstep (the child-process writer)."""
    from hil.config.mission import load_mission
    from hil.run.lockstep import run_lockstep
    path = tmp_path_factory.mktemp("sim") / "sim.mcap"
    run_lockstep(load_mission(), path, duration_s=120.0)
    return path


def test_messages_out_of_order_within_the_window_are_written_in_order(tmp_path):
    path = tmp_path / "order.mcap"
    with McapLog(path, epoch_ns=EPOCH_NS) as log:
        for k in range(200):
            t_s = k * 0.1
            log.write_record(Record("/gyro/nmea", t_s, {"sentence": f"raw {k}"}))
            # a step's records, stamped at the sample time up to 80 ms back, after the raw ones
            log.write_record(Record("/estimate", t_s - 0.08, {"x_m": float(k)}))
        log.write_record(Record("/events", 0.5, {"message": "late by far more than the window"}))
        late = log.late_messages
    assert late == 1
    report = message_order(path)
    assert report.ok and report.messages == 401, report
    times = [t for _, t, _ in read_messages(path, ["/estimate"])]
    assert times == sorted(times) and times[0] == EPOCH_NS - 80_000_000
    # the late one keeps its own time as publish_time, at the log time of the last one written
    with open(path, "rb") as stream:
        event = [m for _s, c, m in make_reader(stream).iter_messages(topics=["/events"])][0]
    assert event.publish_time == EPOCH_NS + 500_000_000 and event.log_time > event.publish_time


def test_a_lockstep_log_is_in_strict_message_order_with_short_chunks(sim_log):
    report = message_order(sim_log)
    assert report.ok and report.messages > 10_000, report
    spans = chunk_spans_s(sim_log)
    assert len(spans) > 100 and max(spans) < CHUNK_S, max(spans)


def write_out_of_order(path: Path, library: str) -> None:
    """An MCAP file whose second message is older than its first, in one chunk."""
    with open(path, "wb") as stream:
        writer = Writer(stream)
        writer.start(profile="", library=library)
        channel = writer.register_channel("/events", "json", writer.register_schema("e", "jsonschema", b"{}"))
        for log_time_ns, text in ((2_000, "second"), (1_000, "first"), (3_000, "third")):
            writer.add_message(channel, log_time=log_time_ns, publish_time=log_time_ns,
                               data=json.dumps({"message": text}).encode())
        writer.finish()


def test_a_foreign_log_is_read_in_log_time_order_and_one_of_ours_out_of_order_is_refused(tmp_path):
    """Our logs are read in file order (their log-time order by the writer's contract); a file of
    another writer is merged by time, and one of ours that breaks the contract is a LogError."""
    foreign = tmp_path / "foreign.mcap"
    write_out_of_order(foreign, "another-writer")
    assert [m["message"] for _, _, m in read_messages(foreign)] == ["first", "second", "third"]
    ours = tmp_path / "ours.mcap"
    write_out_of_order(ours, WRITER_LIBRARY)
    with pytest.raises(LogError, match="follows one at 2000 ns"):
        list(read_messages(ours))


def test_sim_truth_is_stamped_on_the_tick(sim_log):
    control = {t for _, t, _ in read_messages(sim_log, ["/control"])}
    truth = [t for _, t, _ in read_messages(sim_log, ["/sim/truth"])]
    assert len(truth) == len(control) and set(truth) == control


@pytest.mark.parametrize("fraction", [0.0005, 0.2, 0.5, 0.8, 0.999])
def test_recover_keeps_every_complete_chunk_of_a_cut_log(sim_log, tmp_path, fraction):
    whole = sim_log.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(whole[:int(len(whole) * fraction)])
    with pytest.raises(LogError):
        list(read_messages(cut))                      # the mcap reader refuses a cut file
    recovery = recover_log(cut)
    assert cut.read_bytes() == whole[:int(len(whole) * fraction)]   # never written to
    assert recovery.kept_bytes <= len(whole) * fraction
    back = list(read_messages(recovery.output))
    original = list(read_messages(sim_log))
    assert recovery.complete == (len(back) == len(original))   # cut in the summary: all kept
    assert len(back) == recovery.messages
    assert back == original[:len(back)]               # a prefix of the log, nothing altered
    if back:
        # what is lost is the record cut in two: at most one chunk's worth of log time
        next_time = original[len(back)][1] if len(back) < len(original) else back[-1][1]
        assert (next_time - back[-1][1]) / 1e9 <= CHUNK_S + REORDER_WINDOW_S
    assert message_order(recovery.output).ok


def test_recover_stops_at_a_corrupt_chunk_and_keeps_the_ones_before(sim_log, tmp_path):
    """One byte flipped inside the third chunk's compressed records: it no longer decompresses (or
    its CRC fails), so recovery keeps the header, metadata and the two chunks before it and says
    where it stopped."""
    with open(sim_log, "rb") as stream:
        chunks = sorted(make_reader(stream).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)
    third = chunks[2]
    damaged = bytearray(sim_log.read_bytes())
    damaged[third.chunk_start_offset + third.chunk_length - 10] ^= 0xFF
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(damaged))
    recovery = recover_log(bad)
    assert not recovery.complete and recovery.chunks == 2
    assert recovery.kept_bytes == third.chunk_start_offset
    # the reader had read the chunk whole (its length was intact) when its contents failed
    end = third.chunk_start_offset + third.chunk_length
    assert recovery.stopped_because.startswith(f"a corrupt record near byte {end} "), recovery.stopped_because
    back = list(read_messages(recovery.output))
    assert back == list(read_messages(sim_log))[:len(back)] and len(back) == recovery.messages > 0
    assert sum(recovery.topics.values()) == recovery.messages


def test_recover_of_a_complete_log_keeps_everything_and_refuses_to_replace_it(sim_log, tmp_path):
    recovery = recover_log(sim_log, tmp_path / "again.mcap")
    assert recovery.complete and recovery.messages == sum(1 for _ in read_messages(sim_log))
    with pytest.raises(LogError, match="must not replace"):
        recover_log(sim_log, sim_log)


def test_recover_on_the_command_line(sim_log, tmp_path):
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(sim_log.read_bytes()[:200_000])
    done = hil("log", "recover", str(cut), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("recovered ") and "dropped the last" in done.stdout
    assert (tmp_path / "cut-recovered.mcap").exists()
    done = hil("log", "recover", str(cut), "--output", str(tmp_path / "o.mcap"), "--json",
               cwd=tmp_path)
    report = json.loads(done.stdout)
    assert report["output"] == str(tmp_path / "o.mcap") and report["messages"] > 0
    (tmp_path / "text.mcap").write_text("not a log\n")
    for bad in ("text.mcap", "absent.mcap"):
        done = hil("log", "recover", bad, cwd=tmp_path)
        assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1, done.stderr
        assert "Traceback" not in done.stderr and bad in done.stderr


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def readable(path: Path) -> bool:
    try:
        return sum(1 for _ in read_messages(path)) > 0
    except LogError:
        return False


@pytest.mark.realtime
def test_run_killed_with_sigkill_loses_at_most_a_second_and_never_an_earlier_log(tmp_path):
    """`hil run --sim` killed at random moments: every recovered log reaches to within 1 s of the
    kill, is in order with every tick, and the logs of the earlier runs stay byte for byte."""
    seed = random.randrange(1 << 30)
    rng = random.Random(seed)
    logs_dir = tmp_path / "logs"
    earlier: dict[Path, str] = {}
    for run in range(3):
        before = set(logs_dir.glob("*.mcap")) if logs_dir.exists() else set()
        gateway = hil_popen("run", "--sim", "--duration", "120", "--no-plots", "--logs-dir",
                            str(logs_dir), cwd=tmp_path, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
        try:
            def new_log() -> Path | None:
                fresh = [p for p in set(logs_dir.glob("*.mcap")) - before
                         if not p.stem.endswith(("-truth", "-recovered"))]
                return fresh[0] if fresh else None
            wait_until(lambda: new_log() is not None, "the run's log", timeout_s=120)
            log = new_log()
            start_size = log.stat().st_size
            wait_until(lambda: log.stat().st_size > start_size, "the first chunk", timeout_s=120)
            # the kill's moment, at random in the chunk cycle (the test's input, not a wait:
            # what is checked below is measured from the moment itself)
            time.sleep(rng.uniform(0.2, 6.0))
            killed_ns = time.time_ns()
            gateway.send_signal(signal.SIGKILL)
        finally:
            gateway.kill()
            gateway.wait(timeout=30)
        truth = log.with_name(log.stem + "-truth.mcap")
        wait_until(lambda: readable(truth), "the stand-in to finish its truth log", timeout_s=60)
        recovery = recover_log(log)
        back = list(read_messages(recovery.output))
        lost_s = (killed_ns - back[-1][1]) / 1e9
        print(f"run {run} (seed {seed}): killed {back[-1][1] / 1e9 - back[0][1] / 1e9:.1f} s "
              f"into the log; recovered {recovery.messages} messages; lost {lost_s:.3f} s")
        assert lost_s <= 1.0, (seed, run, lost_s)
        assert message_order(recovery.output).ok
        ticks = [m["tick"] for _, _, m in read_messages(recovery.output, ["/loop"])]
        assert ticks and all(b > a for a, b in zip(ticks, ticks[1:]))  # overruns skip numbers
        for path, value in earlier.items():
            assert digest(path) == value, f"run {run} changed {path.name} (seed {seed})"
        for path in (log, truth, recovery.output):
            earlier[path] = digest(path)


def test_the_durability_bounds_are_set_in_the_devices_file(tmp_path):
    from hil.config.devices import load_devices
    from hil.config.strict_toml import ConfigError
    base = ('[dgps]\nendpoint = "udp://127.0.0.1:10110"\n[gyro]\nendpoint = "udp://127.0.0.1:10111"\n'
            '[actuators]\nendpoint = "udpout:127.0.0.1:14550"\n')
    path = tmp_path / "boat.toml"
    path.write_text(base + "[log]\nchunk_s = 0.25\nreorder_window_s = 0.2\nfsync_period_s = 0\n")
    log = load_devices(path).log
    assert (log.chunk_s, log.reorder_window_s, log.fsync_period_s) == (0.25, 0.2, 0.0)
    for text, field in (("chunk_s = 0.8\nreorder_window_s = 0.4", "log"),
                        ("chunk_s = 5.0", "log.chunk_s"), ("fsync_period_s = -1", "log.fsync_period_s")):
        path.write_text(base + "[log]\n" + text + "\n")
        with pytest.raises(ConfigError) as info:
            load_devices(path)
        assert info.value.field == field, info.value
    # fsync after every chunk: the same file, only slower
    with McapLog(tmp_path / "f.mcap", epoch_ns=EPOCH_NS, chunk_s=0.25, fsync_period_s=0.0) as out:
        for k in range(40):
            out.write_record(Record("/loop", k * 0.1, {"tick": k}))
        chunks = out.chunks_written
    assert chunks >= 10 and message_order(tmp_path / "f.mcap").ok


def rule_by_heap(times_ns: list[int], window_ns: int) -> list[tuple[int, int, int]]:
    """The sort buffer's rule written out with a heap (as McapLog had it): (log_time, publish_time,
    sequence) of each message in the order it is written."""
    held: list[tuple[int, int]] = []
    newest = written = None
    out: list[tuple[int, int, int]] = []

    def release(up_to: int | None) -> None:
        nonlocal written
        while held and (up_to is None or held[0][0] <= up_to):
            t_ns, sequence = heapq.heappop(held)
            log_time = t_ns if written is None or t_ns >= written else written
            out.append((log_time, t_ns, sequence))
            written = log_time

    for sequence, t_ns in enumerate(times_ns, start=1):
        heapq.heappush(held, (t_ns, sequence))
        newest = t_ns if newest is None else max(newest, t_ns)
        if held[0][0] <= newest - window_ns:
            release(newest - window_ns)
    release(None)
    return out


@settings(max_examples=100, deadline=None)
@given(st.lists(st.integers(0, 3_000_000_000), max_size=120))
def test_the_sort_buffer_writes_in_the_order_of_the_rule(tmp_path_factory, times_ns):
    """McapLog's sorted-list buffer against the rule by a heap: any arrival order, late ones too."""
    path = tmp_path_factory.mktemp("rule") / "rule.mcap"
    with McapLog(path, epoch_ns=EPOCH_NS) as log:
        for t_ns in times_ns:
            log.write("/events", EPOCH_NS + t_ns, {"message": "m"})
    with open(path, "rb") as stream:
        written = [(m.log_time - EPOCH_NS, m.publish_time - EPOCH_NS, m.sequence)
                   for m in StreamReader(stream).records if isinstance(m, Message)]
    assert written == rule_by_heap(times_ns, round(REORDER_WINDOW_S * 1e9))
