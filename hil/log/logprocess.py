"""An MCAP log written by a process of its own, for runs bound by one core (lockstep).

Encoding the records as JSON and framing them as MCAP is about a quarter of a lockstep run; here
the framing (the sort buffer, chunks, zstd) happens in a child process on the other core while the
caller batches the records and encodes each batch's messages in one orjson call (cheaper than
pickling them, and it spares the child unpickling and encoding them). The file is the one McapLog
writes in-process, byte for byte (the child *is* an McapLog).

The child is ``python -m hil.log.logprocess PATH EPOCH_NS`` in a session of its own: it does not
re-import the caller's main module (as multiprocessing would), Ctrl-C on the terminal does not
reach it, and when the caller dies its stdin ends and it still finishes the file. Protocol: the
metadata and then batches as pickles on its stdin, None to end (a batch: topics, times_s, the
messages' JSON, a refusal: LogProcess._send_batch); one status line back on its stdout after
opening (``ready`` or ``error TEXT``) and one at the end (``done MESSAGES`` or ``error TEXT``),
both read by the caller at close. A message that cannot be encoded (a type JSON has no form for)
is reported so too, at close, the records before it written, as when the child encoded them.

Not for the real-time loop: there the writer must drop records when it falls behind
(hil/run/realtime.py), whereas this one never drops and makes the caller wait when the child is busy.

Errors: a log that cannot be opened raises LogError at construction (the caller tries the file
itself); one that fails while being written (disk full, the child killed) raises LogError at close,
after the caller's run has ended.
"""
from __future__ import annotations

import fcntl
import gc
import pickle
import signal
import subprocess
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import BinaryIO

from hil.base.own_process import module_command
from hil.core.records import Record
from hil.log.json_message import encode_batch, encode_until_refused, split_batch
from hil.log.mcaplog import LogError, McapLog

BATCH_RECORDS = 2000   # about 0.1 MB pickled: few writes, and the child starts early
BATCH_SPAN_S = 0.25
"""Longest log-time span of a batch (s): a killed caller loses at most this much besides what its
child holds (McapLog's reorder window and open chunk), so the log's 1 s bound holds here too."""
PIPE_BYTES = 1 << 20
"""The pipe to the child (Linux's default ceiling for a user, fs.pipe-max-size): room for the
batches of the child's start-up, about a second of a lockstep run's records."""


class LogProcess:
    """McapLog's writing interface (write_record, write_records, close, with) over a child process."""

    def __init__(self, path: str | Path, metadata: dict[str, dict[str, str]] | None = None,
                 epoch_ns: int = 0) -> None:
        self.path = Path(path)
        self.messages_written = 0
        self._batch: list[Record] = []
        self._refused = False   # a message could not be encoded: nothing more is sent
        self._closed = False
        self._child_gone = False
        # the caller finds out at once whether the file can be written (McapLog's own checks), and
        # does not wait for the child to start up (a quarter of a second of imports): the pipe
        # holds the first batches meanwhile, and the child's "ready" is read at close
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            with open(self.path, "wb"):
                pass
        except OSError as exc:
            raise LogError(f"{self.path}: cannot write the log ({exc.strerror or exc})") from None
        command, env = module_command("hil.log.logprocess", str(self.path), str(epoch_ns))
        self._process = subprocess.Popen(
            command, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
            env=env, start_new_session=True)
        assert self._process.stdin is not None and self._process.stdout is not None
        self._stdin: BinaryIO = self._process.stdin
        self._pickler = pickle.Pickler(self._stdin, protocol=pickle.HIGHEST_PROTOCOL)
        try:
            fcntl.fcntl(self._stdin.fileno(), fcntl.F_SETPIPE_SZ, PIPE_BYTES)
        except OSError:
            pass  # above the system's pipe-max-size: the default pipe, the caller waits sooner
        self._send(metadata)

    def _answer(self) -> tuple[str, str]:
        line = self._process.stdout.readline().decode(errors="replace").rstrip("\n")
        if not line:
            return "error", (f"{self.path}: the log writer process died "
                             f"(exit code {self._process.wait(timeout=30)}); the file is incomplete")
        status, _, text = line.partition(" ")
        return status, text

    def _send(self, item: object) -> None:
        if self._child_gone:
            return
        try:
            self._pickler.dump(item)
            self._pickler.clear_memo()   # each item a pickle of its own, as pickle.load reads them
            self._stdin.flush()
        except OSError:  # BrokenPipeError and kin: the child is gone, close() says so
            self._child_gone = True

    def write_record(self, record: Record) -> None:
        self.write_records((record,))

    def write_records(self, records: Iterable[Record]) -> None:
        batch = self._batch
        batch.extend(records)
        if batch and (len(batch) >= BATCH_RECORDS or batch[-1][1] - batch[0][1] >= BATCH_SPAN_S):
            self._send_batch()

    def _send_batch(self) -> None:
        """The batch's topics, times and messages' JSON (hil.log.json_message.encode_batch: one
        encoder call for all, cheaper here than pickling the messages and cheaper for the child
        than unpickling and encoding them); after a message that cannot be encoded, the refusal
        (the child writes what came before it and reports the error at close) and nothing more."""
        batch, self._batch = self._batch, []
        if not batch or self._refused:
            return
        topics, times_s, messages = zip(*batch)
        try:
            self._send((topics, times_s, encode_batch(messages), None))
        except TypeError:
            encoded, refused = encode_until_refused(messages)
            self._refused = True
            count = len(encoded) + 1
            self._send((topics[:count], times_s[:count], encoded,
                        f"{type(refused).__name__}: {refused}"))

    def _finish_process(self) -> None:
        try:
            self._stdin.close()
        except OSError:
            pass
        self._process.wait(timeout=30)
        self._process.stdout.close()

    def close(self) -> None:
        """Send what is batched, let the child finish the file, wait for it. Safe to call twice."""
        if self._closed:
            return
        self._closed = True
        try:
            self._send_batch()
            self._send(None)
            status, text = self._answer()      # the child's "ready" (or why not)
            if status == "ready":
                status, text = self._answer()  # "done MESSAGES"
        finally:
            self._finish_process()
        if status != "done":
            raise LogError(text)
        self.messages_written = int(text)

    def __enter__(self) -> LogProcess:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


def _serve(path: str, epoch_ns: int, requests: BinaryIO, answers: BinaryIO) -> None:
    """The child: open the log, answer, write every batch until None or the end of the input
    (the caller died: finish the file anyway), answer."""
    def answer(text: str) -> None:
        try:
            answers.write(text.encode() + b"\n")
            answers.flush()
        except BrokenPipeError:
            pass  # the caller is gone (it does not wait for "ready"): the file is finished all the same

    metadata = pickle.load(requests)
    try:
        log = McapLog(path, metadata, epoch_ns=epoch_ns)
    except OSError as exc:
        answer(f"error {path}: cannot write the log ({exc.strerror or exc})")
        return
    answer("ready")
    failure = ""
    with log:
        while True:
            try:
                batch = pickle.load(requests)
            except EOFError:
                break
            if batch is None:
                break
            if failure:
                continue  # keep reading so the caller never blocks on a full pipe
            try:
                failure = _write_batch(log, *batch)
            except Exception as exc:  # reported to the caller at close, with the file named
                failure = f"{type(exc).__name__}: {exc}"
            if failure:
                failure = f"{path}: writing the log failed ({failure})"
    answer(f"error {failure}" if failure else f"done {log.messages_written}")


def _write_batch(log: McapLog, topics: tuple[str, ...], times_s: tuple[float, ...],
                 encoded: bytes | list[bytes], refusal: str | None) -> str | None:
    """Write one batch of LogProcess._send_batch; the refusal it carries, if any."""
    datas = split_batch(encoded, len(topics) - (refusal is not None))
    log.write_encoded(topics, times_s, datas)
    if refusal is not None:
        log.refuse(topics[len(datas)], times_s[len(datas)])
    return refusal


def main(argv: list[str]) -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # what is imported lives to the end and the batches make no cycles: collect rarely, never
    # through the modules (as the lockstep loop does, hil/run/lockstep.py)
    gc.freeze()
    gc.set_threshold(50_000, 50, 50)
    try:
        _serve(argv[0], int(argv[1]), sys.stdin.buffer, sys.stdout.buffer)
    except Exception as exc:  # the caller reports it as a LogError naming the file
        sys.stdout.buffer.write(f"error {argv[0]}: the log writer failed "
                                f"({type(exc).__name__}: {exc})\n".encode())
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
