"""The log written by a child process (lockstep's writer): the same file as McapLog writes, and
every failure a LogError naming the file, never a hang or a traceback."""
from __future__ import annotations

import os
import signal
import subprocess
import sys

import pytest

from hil.core.records import Record, event
from hil.log.logprocess import BATCH_RECORDS, LogProcess
from hil.log.mcaplog import LogError, McapLog, read_messages
from support import wait_until

METADATA = {"mission": {"name": "test", "rate_hz": "10.0"}}
EPOCH_NS = 1_700_000_000_000_000_000


def records(n: int) -> list[Record]:
    """A mix of topics, a stamped one (foxglove.LocationFix) and events among them."""
    out = []
    for k in range(n):
        t_s = k * 0.1
        out.append(Record("/estimate", t_s, {"x_m": k * 0.5, "y_m": -k / 3, "psi_deg": k % 360,
                                             "u_m_s": 0.8, "v_m_s": 0.01, "r_deg_s": -0.2}))
        if k % 5 == 0:
            out.append(Record("/dgps/fix", t_s, {"latitude": 53.8 + k * 1e-7, "longitude": 20.4,
                                                 "altitude": 0.0, "position_covariance": [0.0] * 9,
                                                 "position_covariance_type": 0,
                                                 "frame_id": "dgps"}))
        if k % 700 == 0:
            out.append(event(t_s, "info", "test.mark", f"record {k}"))
    return out


def test_same_file_as_the_in_process_writer(tmp_path):
    batch = records(2 * BATCH_RECORDS)   # several batches, and a partial one at close
    with McapLog(tmp_path / "in.mcap", METADATA, epoch_ns=EPOCH_NS) as log:
        log.write_records(batch[:10])
        for record in batch[10:]:
            log.write_record(record)
    with LogProcess(tmp_path / "child.mcap", METADATA, epoch_ns=EPOCH_NS) as log:
        log.write_records(batch[:10])
        for record in batch[10:]:
            log.write_record(record)
    assert log.messages_written == len(batch)
    assert (tmp_path / "child.mcap").read_bytes() == (tmp_path / "in.mcap").read_bytes()
    back = list(read_messages(tmp_path / "child.mcap", ["/estimate"]))
    assert len(back) == 2 * BATCH_RECORDS and back[-1][1] == EPOCH_NS + round(batch[-1].t_s * 1e9)


def test_the_child_runs_the_callers_code_whatever_the_working_directory_holds(tmp_path, monkeypatch):
    """`python -m` puts the working directory first on sys.path: a run started beside another
    checkout (or any directory named hil) must not have its writer import that one's code."""
    decoy = tmp_path / "elsewhere" / "hil"
    decoy.mkdir(parents=True)
    (decoy / "__init__.py").write_text("raise ImportError('the decoy hil package was imported')\n")
    monkeypatch.chdir(decoy.parent)
    with LogProcess(tmp_path / "run.mcap", METADATA, epoch_ns=EPOCH_NS) as log:
        log.write_records(records(20))
    assert log.messages_written == len(records(20))
    assert len(list(read_messages(tmp_path / "run.mcap", ["/estimate"]))) == 20


def test_a_log_that_cannot_be_opened_is_refused_at_once(tmp_path):
    (tmp_path / "a-file").write_text("")
    with pytest.raises(LogError, match=r"a-file/run.mcap: cannot write the log"):
        LogProcess(tmp_path / "a-file" / "run.mcap")
    with pytest.raises(LogError, match="cannot write the log"):
        LogProcess(tmp_path)             # a directory


@pytest.mark.realtime
def test_a_writer_killed_mid_run_is_reported_at_close_without_a_hang(tmp_path):
    log = LogProcess(tmp_path / "run.mcap")
    log.write_records(records(BATCH_RECORDS))
    os.kill(log._process.pid, signal.SIGKILL)
    log._process.wait(timeout=10)
    log.write_records(records(3 * BATCH_RECORDS))   # the caller's run goes on, nothing raised
    with pytest.raises(LogError, match=r"run.mcap: the log writer process died \(exit code -9\)"):
        log.close()
    log.close()                                     # twice is harmless


def test_sim_with_an_unwritable_log_gets_one_line_and_status_2(tmp_path):
    (tmp_path / "a-file").write_text("")
    done = subprocess.run([sys.executable, "-m", "hil.cli", "sim", "--duration", "5", "--no-plots",
                           "--log", str(tmp_path / "a-file" / "run.mcap")],
                          capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "a-file/run.mcap: cannot be written" in lines[0], done.stderr


CALLER = """\
import os, signal, sys
from hil.log.logprocess import LogProcess
from hil.core.records import Record
with LogProcess(sys.argv[1]) as log:
    for k in range(5000):
        log.write_record(Record('/estimate', k * 0.1, {'x_m': float(k)}))
    log._send_batch()
    os.killpg(os.getpgrp(), getattr(signal, sys.argv[2]))   # as Ctrl-C does: the whole group
    signal.pause()
"""


def as_from_a_shell() -> None:
    """In the caller before it starts: Ctrl-C at its default and no signal blocked, as a shell
    starts a program, whatever the test's own process was left with (a pytest-xdist worker that
    had run other tests started it with SIGINT not acted on, and it paused for good)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_SETMASK, [])


@pytest.mark.realtime
@pytest.mark.parametrize("signal_name", ["SIGINT", "SIGKILL"])
def test_the_file_is_finished_when_the_caller_is_interrupted_or_killed(tmp_path, signal_name):
    """Ctrl-C: the caller closes the log on its way out. SIGKILL: the child, in a session of its
    own, sees its input end and finishes the file by itself."""
    script = tmp_path / "caller.py"
    script.write_text(CALLER)
    log_path = tmp_path / "run.mcap"
    done = subprocess.run([sys.executable, str(script), str(log_path), signal_name],
                          capture_output=True, text=True, timeout=60, start_new_session=True,
                          preexec_fn=as_from_a_shell)
    assert done.returncode == -getattr(signal, signal_name), done.stderr   # died of it
    def finished() -> bool:
        try:
            return len(list(read_messages(log_path, ["/estimate"]))) == 5000
        except LogError:
            return False
    wait_until(finished, "the finished log")


def test_a_message_that_cannot_be_encoded_fails_at_close_with_the_in_process_writers_file(tmp_path):
    """The caller encodes the messages now: the one refused (on a topic not seen before) ends
    the log as when the child encoded it, the records before it written, the error at close."""
    batch = records(40)
    refused = Record("/guidance", 1.55, {"leg": b"no JSON for bytes"})
    with McapLog(tmp_path / "in.mcap", METADATA, epoch_ns=EPOCH_NS) as log:
        log.write_records(batch[:10])
        with pytest.raises(TypeError, match="not JSON serializable: bytes"):
            log.write_records(batch[10:20] + [refused] + batch[20:])
    log = LogProcess(tmp_path / "child.mcap", METADATA, epoch_ns=EPOCH_NS)
    log.write_records(batch[:10])
    log.write_records(batch[10:20] + [refused] + batch[20:])
    log.write_records(records(3))                    # after the refusal: nothing more
    with pytest.raises(LogError, match=r"child.mcap: writing the log failed \(TypeError: "
                                       r"Type is not JSON serializable: bytes\)"):
        log.close()
    assert (tmp_path / "child.mcap").read_bytes() == (tmp_path / "in.mcap").read_bytes()
    assert len(list(read_messages(tmp_path / "child.mcap"))) == 20
