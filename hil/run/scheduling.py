"""How the real-time run is scheduled: SCHED_FIFO for the loop thread and its helpers, and the
interpreter's thread switch interval.

After start-up the loop thread asks for SCHED_FIFO (devices file ``loop.realtime_priority``) and,
when granted (root or CAP_SYS_NICE), puts the run's helper threads (readers, link, log writer,
status line) on SCHED_FIFO one priority below: otherwise a helper holding the GIL can be preempted
by another process while the loop waits for the GIL (a priority inversion). The interpreter's
thread switch interval is lowered from 5 ms to :data:`SWITCH_INTERVAL_S`, because a helper thread
holding the GIL (the log writer serializing JSON) otherwise delays the loop's wake-up by up to the
switch interval. Both are undone for the loop thread when the run ends; what was obtained is
reported either way (event ``gateway.scheduling``, the run's result).
"""
from __future__ import annotations

import os
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager

SWITCH_INTERVAL_S = 0.0005
"""GIL switch interval during a run (s): a waiting loop thread gets the GIL within this."""


@contextmanager
def realtime_scheduling(priority: int, log_event: Callable[[str, str, str], None]) -> Iterator[str]:
    """While inside, this thread at SCHED_FIFO priority (0: not asked for), the helper threads
    running now one below, and the switch interval at SWITCH_INTERVAL_S; yields what was obtained
    (also logged through log_event(level, name, message)). Call it once the helpers have started."""
    previous_switch_s = sys.getswitchinterval()
    try:
        text = (request_realtime_priority(priority) if priority > 0
                else "SCHED_FIFO not asked for (loop.realtime_priority = 0)")
        if priority > 0 and os.sched_getscheduler(0) == os.SCHED_FIFO:
            helpers = _helpers_to_fifo(max(1, priority - 1))
            text += f"; {helpers} helper threads at SCHED_FIFO priority {max(1, priority - 1)}"
        log_event("info", "gateway.scheduling", f"{text}; GIL switch interval "
                                                f"{SWITCH_INTERVAL_S * 1e3:g} ms")
        sys.setswitchinterval(SWITCH_INTERVAL_S)
        yield text
    finally:
        sys.setswitchinterval(previous_switch_s)
        _back_to_sched_other()


def request_realtime_priority(priority: int = 10) -> str:
    """Ask for SCHED_FIFO; return what was obtained, as text for the events log."""
    if not hasattr(os, "sched_setscheduler"):
        return "SCHED_FIFO not available on this system"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        return f"SCHED_FIFO priority {priority}"
    except (PermissionError, OSError) as exc:
        return f"SCHED_FIFO not permitted ({exc.strerror or exc}); running SCHED_OTHER"


def _helpers_to_fifo(priority: int) -> int:
    """Put this process's other threads on SCHED_FIFO just below the loop; return how many.

    Why: the loop needs the GIL to run, and a SCHED_OTHER thread holding it (the log writer, a
    reader) can be preempted by any other process for a whole time slice while the loop waits:
    a priority inversion through the GIL, measured at up to 57 ms of lateness with a CPU hog on
    the other core. On SCHED_FIFO those threads finish their short work at once; they block on
    I/O or a queue the rest of the time, so they cannot monopolize a core.
    """
    count = 0
    for thread in threading.enumerate():
        if thread is threading.current_thread() or thread.native_id is None:
            continue
        try:
            os.sched_setscheduler(thread.native_id, os.SCHED_FIFO, os.sched_param(priority))
            count += 1
        except OSError:  # a thread that has just ended, or no permission: stays SCHED_OTHER
            pass
    return count


def _back_to_sched_other() -> None:
    if hasattr(os, "sched_setscheduler"):
        try:
            if os.sched_getscheduler(0) != os.SCHED_OTHER:
                os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            pass
