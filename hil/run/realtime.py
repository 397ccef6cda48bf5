"""The fixed-rate real-time loop and the off-thread log writer.

Loop: absolute deadlines t_k = t_0 + k / rate on the monotonic clock. Each tick sleeps to its deadline,
runs the tick function, and records its lateness (start − deadline) and execution time. A tick that
ends after the next deadline is an overrun: the missed deadlines are skipped and counted, never run
as a burst of catch-up ticks. Garbage collection: after start-up everything alive is frozen
(gc.freeze) and automatic collection is disabled; a young-generation collection runs only in a
tick's slack when more than half the period remains, so a collection never delays a deadline.
Scheduling (SCHED_FIFO, the GIL switch interval) is hil.run.scheduling's.

Log writer: the loop hands records to a bounded queue; a writer thread drains it to the MCAP file.
A slow disk never stalls control: when the queue is full the record is dropped and counted. When
no record has come for IDLE_FLUSH_S the writer flushes the log (McapLog.flush: every held message
and the open chunk onto the file), so a quiet log is never more than that behind on disk.

A failing disk (full, a write error) never stops the loop either: the writer keeps the first error
(``error``) and counts the failed writes (``failures``), and the run reads ``failure`` each tick
to raise ``log.failed`` at once (hil.run.boat). ``close`` never raises: an error while closing is
kept the same way, and what reached the disk is left for ``hil log recover``.
"""
from __future__ import annotations

import gc
import queue
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from hil.core.records import Record
from hil.log.mcaplog import McapLog

# Sleep to this long before a deadline, then spin: time.sleep overshoots by ~50–100 µs on Linux.
SPIN_MARGIN_S = 0.0002
GC_SLACK_FRACTION = 0.5
IDLE_FLUSH_S = 0.25
"""A log writer with nothing queued for this long (s) flushes what it holds to the file."""


@dataclass
class LoopStats:
    ticks: int = 0
    overruns: int = 0
    skipped_deadlines: int = 0
    max_latency_s: float = 0.0
    max_exec_s: float = 0.0


class RealtimeLoop:
    """Calls tick(k, deadline_s) at a fixed rate until stop() or the duration has elapsed.

    tick returns nothing; the loop logs per tick (tick, latency_s, exec_s, overrun) to on_tick_stats.
    """

    def __init__(self, rate_hz: float, tick: Callable[[int, float], None],
                 on_tick_stats: Callable[[int, float, float, float, bool], None] | None = None,
                 clock: Callable[[], float] = time.monotonic, manage_gc: bool = True) -> None:
        if not 0 < rate_hz <= 1000:
            raise ValueError(f"loop rate must be in (0, 1000] Hz, got {rate_hz}")
        self.period_s = 1.0 / rate_hz
        self._tick = tick
        self._on_tick_stats = on_tick_stats
        self._clock = clock
        self._manage_gc = manage_gc
        self._stop = threading.Event()
        self.stats = LoopStats()

    def stop(self) -> None:
        self._stop.set()

    def _sleep_until(self, deadline_s: float) -> None:
        while True:
            remaining = deadline_s - self._clock()
            if remaining <= 0:
                return
            if remaining > 0.05:  # long waits wake early on stop()
                if self._stop.wait(remaining - SPIN_MARGIN_S):
                    return
            elif remaining > SPIN_MARGIN_S:
                time.sleep(remaining - SPIN_MARGIN_S)

    def run(self, duration_s: float | None = None) -> LoopStats:
        if self._manage_gc:
            gc.collect()
            gc.freeze()
            gc.disable()
        try:
            start_s = self._clock() + self.period_s
            end_s = None if duration_s is None else start_s + duration_s
            k = 0
            while not self._stop.is_set():
                deadline_s = start_s + k * self.period_s
                if end_s is not None and deadline_s >= end_s + 1e-9:
                    break
                self._sleep_until(deadline_s)
                if self._stop.is_set():
                    break
                began_s = self._clock()
                self._tick(k, deadline_s)
                ended_s = self._clock()
                latency_s, exec_s = began_s - deadline_s, ended_s - began_s
                next_k = k + 1
                overrun = ended_s > start_s + next_k * self.period_s
                if overrun:
                    # skip every deadline already passed: resume at the first one in the future
                    missed = int((ended_s - start_s) / self.period_s) + 1 - next_k
                    self.stats.overruns += 1
                    self.stats.skipped_deadlines += missed
                    next_k += missed
                self.stats.ticks += 1
                self.stats.max_latency_s = max(self.stats.max_latency_s, latency_s)
                self.stats.max_exec_s = max(self.stats.max_exec_s, exec_s)
                if self._on_tick_stats is not None:
                    self._on_tick_stats(k, deadline_s, latency_s, exec_s, overrun)
                if self._manage_gc and (start_s + next_k * self.period_s - self._clock()
                                        > GC_SLACK_FRACTION * self.period_s):
                    gc.collect(0)
                k = next_k
        finally:
            if self._manage_gc:
                gc.enable()
                gc.unfreeze()
        return self.stats


class AsyncLogWriter:
    """Records in through a bounded queue, written to an McapLog by a thread of its own."""

    def __init__(self, log: McapLog, max_records: int = 100_000) -> None:
        self.log = log
        self.dropped = 0
        self.written = 0  # records written so far (read by hil.run.health to see a stall)
        self.failures = 0  # writes, flushes and the close that raised
        self.failure: str | None = None  # the first failure, one line (read by the loop each tick)
        self._queue: queue.Queue[Record | None] = queue.Queue(maxsize=max_records)
        self._thread = threading.Thread(target=self._drain, name="mcap-writer", daemon=True)
        self._thread.start()
        self.error: BaseException | None = None

    def put(self, record: Record) -> None:
        try:
            self._queue.put_nowait(record)
        except queue.Full:
            self.dropped += 1

    @property
    def backlog(self) -> int:
        """Records queued and not yet written."""
        return self._queue.qsize()

    def put_all(self, records: Iterable[Record]) -> None:
        for record in records:
            self.put(record)

    def _drain(self) -> None:
        while True:
            try:
                record = self._queue.get(timeout=IDLE_FLUSH_S)
            except queue.Empty:
                self._guarded(self.log.flush)
                continue
            if record is None:
                return
            if self._guarded(self.log.write_record, record):
                self.written += 1

    def _guarded(self, action: Callable[..., None], *args: object) -> bool:
        """True when the action succeeded; the first failure is kept (``error``, ``failure``) and
        every one counted."""
        try:
            action(*args)
            return True
        except BaseException as exc:  # a failing disk must not kill the loop: the run raises log.failed
            self.failures += 1
            if self.error is None:
                self.error = exc
                self.failure = describe_failure(exc)
            return False

    def close(self) -> None:
        """Write everything queued, then close the log properly; a failure is kept, not raised."""
        self._queue.put(None)
        self._thread.join()
        self._guarded(self.log.close)


def describe_failure(exc: BaseException) -> str:
    """One line for a failed log write: ``[Errno 28] No space left on device`` or the exception."""
    if isinstance(exc, OSError) and exc.strerror:
        return f"[Errno {exc.errno}] {exc.strerror}" if exc.errno else exc.strerror
    return f"{type(exc).__name__}: {exc}"
