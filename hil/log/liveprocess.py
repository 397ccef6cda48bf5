"""The live view's server (hil/log/live.py) in a process of its own, fed records through a pipe.

Why a process: foxglove-sdk's ``channel.log`` holds the GIL while it hands a message to the
server's queues, and with a client subscribed that call was seen taking milliseconds on a loaded
machine; a thread of the gateway's process holding the GIL that long delays the loop's wake-up (the
loop benchmark's "viewer" case at 50 Hz measured p99 lateness 1.6 ms against 0.02 ms without, before
this). In a child process the SDK shares no GIL with the loop.

Parent side, ``LiveProcess``: ``write_record`` only puts the record into a bounded queue (dropped
and counted when full: a viewer never slows the log); a feeder thread drains the queue, pickles
the batch and writes it to the child's stdin (the write releases the GIL; if the child is slow the
feeder waits, nobody else). The child is ``python -m hil.log.liveprocess HOST PORT EPOCH_NS``;
it answers one line on stdout: ``ready PORT`` or ``error TEXT`` (e.g. the port is taken), which
the constructor turns into a LiveError. Closing ends its input; it stops the server and exits.
"""
from __future__ import annotations

import pickle
import queue
import signal
import subprocess
import sys
import threading
from collections.abc import Iterable
from typing import BinaryIO

from hil.base.own_process import module_command
from hil.core.records import Record
from hil.log.live import LiveError, LiveServer

QUEUE_RECORDS = 20_000
"""Records waiting for the child before new ones are dropped (a few seconds of a 50 Hz run)."""
BATCH_RECORDS = 500


class LiveProcess:
    """LiveServer's writing interface (write_record, write_records, close) over a child process."""

    def __init__(self, host: str, port: int, epoch_ns: int = 0, topics: Iterable[str] = ()) -> None:
        command, env = module_command("hil.log.liveprocess", host, str(port), str(epoch_ns))
        self._process = subprocess.Popen(
            command, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
            env=env, start_new_session=True)
        assert self._process.stdin is not None and self._process.stdout is not None
        self._stdin: BinaryIO = self._process.stdin
        self._send(list(topics))
        status, _, text = self._process.stdout.readline().decode(errors="replace").strip().partition(" ")
        if status != "ready":
            self._process.stdin.close()
            self._process.wait(30)
            raise LiveError(text or f"the live view process exited ({self._process.returncode})")
        self.host, self.port = host, int(text)
        self.dropped = 0
        self._queue: queue.Queue[Record | None] = queue.Queue(maxsize=QUEUE_RECORDS)
        self._feeder = threading.Thread(target=self._feed, name="live-feeder", daemon=True)
        self._feeder.start()
        self._closed = False

    def _send(self, item: object) -> bool:
        try:
            pickle.dump(item, self._stdin, protocol=pickle.HIGHEST_PROTOCOL)
            self._stdin.flush()
            return True
        except (OSError, ValueError):  # the child is gone: the live view ends, the run goes on
            return False

    def write_record(self, record: Record) -> None:
        try:
            self._queue.put_nowait(record)
        except queue.Full:
            self.dropped += 1

    def write_records(self, records: Iterable[Record]) -> None:
        for record in records:
            self.write_record(record)

    def _feed(self) -> None:
        alive = True
        while True:
            batch = [self._queue.get()]
            while len(batch) < BATCH_RECORDS:
                try:
                    batch.append(self._queue.get_nowait())
                except queue.Empty:
                    break
            done = batch[-1] is None
            records = [tuple(r) for r in batch if r is not None]
            if alive and records:
                alive = self._send(records)
            if done:
                return

    def close(self) -> None:
        """Send what is queued, end the child's input, wait for it. Safe to call twice."""
        if self._closed:
            return
        self._closed = True
        self._queue.put(None)
        self._feeder.join(30)
        try:
            self._stdin.close()
        except OSError:
            pass
        try:
            self._process.wait(30)
        except subprocess.TimeoutExpired:
            self._process.kill()
            self._process.wait()
        self._process.stdout.close()


def _serve(host: str, port: int, epoch_ns: int, requests: BinaryIO, answers: BinaryIO) -> None:
    topics = pickle.load(requests)
    try:
        server = LiveServer(host, port, epoch_ns=epoch_ns, topics=topics)
    except LiveError as exc:
        answers.write(f"error {exc}\n".encode())
        answers.flush()
        return
    answers.write(f"ready {server.port}\n".encode())
    answers.flush()
    try:
        while True:
            try:
                batch = pickle.load(requests)
            except EOFError:
                break
            server.write_records(Record(*fields) for fields in batch)
    finally:
        server.close()


def main(argv: list[str]) -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the gateway's; it closes our input
    _serve(argv[0], int(argv[1]), int(argv[2]), sys.stdin.buffer, sys.stdout.buffer)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
