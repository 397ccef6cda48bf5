"""The run's own health, watched outside the step and fed to its alarms (hil.core.alarms.AlarmMatrix.observe).

- ``loop.overrun_streak``: ``failsafe.overrun_streak`` loop overruns in a row (counted per tick by
  :class:`OverrunStreak` on the loop's thread, from the loop's own statistics);
- ``log.writer``: the log writer has written nothing for ``failsafe.log_stall_s`` while records
  wait, or has dropped records within the last ``log_stall_s``;
- ``disk.nearly_full``: less than ``failsafe.disk_min_free_mb`` free where the log is written.

The last two are judged by :class:`RunHealth` on a thread of its own every :data:`HEALTH_PERIOD_S`
(statvfs and the writer's counters), so no file-system call ever runs on the loop's thread; the
loop reads the causes it published (a dict swapped whole, atomic under the GIL).
"""
from __future__ import annotations

import shutil
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from hil.core.alarms import FailsafeSettings
    from hil.run.realtime import AsyncLogWriter

HEALTH_PERIOD_S = 0.5
"""How often the log writer and the disk are looked at (s)."""


class OverrunStreak:
    """Consecutive loop overruns; cause text while the streak is at or above its limit."""

    def __init__(self, limit: int) -> None:
        self.limit = limit
        self.streak = 0

    def tick(self, overrun: bool) -> str | None:
        self.streak = self.streak + 1 if overrun else 0
        return (f"{self.streak} loop overruns in a row (limit {self.limit})"
                if self.streak >= self.limit else None)


def disk_cause(path: Path, min_free_mb: float) -> str | None:
    """Cause text when the file system holding path has less than min_free_mb free."""
    try:
        free_mb = shutil.disk_usage(path).free / 1e6
    except OSError as exc:
        return f"free space of {path} unknown ({exc.strerror or exc})"
    return (f"{megabytes(free_mb)} MB free on the log's disk (limit {min_free_mb:g} MB)"
            if free_mb < min_free_mb else None)


def megabytes(value_mb: float) -> str:
    """A size in MB with the precision that matters near empty: 0.43, 9.87, 123."""
    return f"{value_mb:.2f}" if value_mb < 10 else f"{value_mb:.0f}"


class WriterWatch:
    """The log writer's progress between looks: stalled (records waiting, none written for stall_s)
    or dropping (records dropped in the last stall_s)."""

    def __init__(self, writer: AsyncLogWriter, stall_s: float) -> None:
        self.writer = writer
        self.stall_s = stall_s
        self._written = writer.written
        self._progress_s: float | None = None
        self._dropped = writer.dropped
        self._drop_s: float | None = None

    def cause(self, now_s: float) -> str | None:
        writer = self.writer
        if self._progress_s is None:
            self._progress_s = now_s
        if writer.written != self._written or writer.backlog == 0:
            self._written, self._progress_s = writer.written, now_s
        if writer.dropped != self._dropped:
            self._drop_s, self._dropped = now_s, writer.dropped
        if self._drop_s is not None and now_s - self._drop_s <= self.stall_s:
            return f"log writer dropped records ({writer.dropped} so far): its queue is full"
        if now_s - self._progress_s >= self.stall_s:
            return (f"log writer stalled: nothing written for {now_s - self._progress_s:.1f} s, "
                    f"{writer.backlog} records waiting")
        return None


class RunHealth:
    """Watches the log writer and the disk on its own thread (see the module docstring)."""

    def __init__(self, writer: AsyncLogWriter, log_path: Path, settings: FailsafeSettings,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self._watch = WriterWatch(writer, settings.log_stall_s)
        self._directory = log_path.parent if str(log_path.parent) else Path(".")
        self._min_free_mb = settings.disk_min_free_mb
        self._clock = clock
        self.causes: dict[str, str | None] = {"log.writer": None, "disk.nearly_full": None}
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self._run, name="run-health", daemon=True)

    def start(self) -> RunHealth:
        self._thread.start()
        return self

    def look(self) -> dict[str, str | None]:
        """One look at the writer and the disk; publishes and returns the causes."""
        self.causes = {"log.writer": self._watch.cause(self._clock()),
                       "disk.nearly_full": disk_cause(self._directory, self._min_free_mb)}
        return self.causes

    def _run(self) -> None:
        while not self._stopping.wait(HEALTH_PERIOD_S):
            self.look()

    def stop(self) -> None:
        self._stopping.set()
        if self._thread.is_alive():
            self._thread.join(2.0)
