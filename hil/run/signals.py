"""Signals of a run's process: SIGINT and SIGTERM stop the run properly (the log closed, the
actuators midships and stopped), SIGUSR1 acknowledges its alarms on a headless run. Installed by the
command that owns the process, around the run (handlers can only be set on the main thread)."""
from __future__ import annotations

import signal
from collections.abc import Callable, Iterator
from contextlib import contextmanager


@contextmanager
def acknowledge_on_signal(acknowledge: Callable[[str], None],
                          signum: int = signal.SIGUSR1) -> Iterator[None]:
    """While inside, SIGUSR1 acknowledges the alarms (a headless run: ``kill -USR1 PID``)."""
    previous = signal.signal(signum, lambda number, _frame: acknowledge(signal.Signals(number).name))
    try:
        yield
    finally:
        signal.signal(signum, previous)


@contextmanager
def stop_on_signals(stop: Callable[[str], None],
                    signals: tuple[int, ...] = (signal.SIGINT, signal.SIGTERM)) -> Iterator[None]:
    """While inside, SIGINT/SIGTERM call stop("SIGINT"/"SIGTERM") instead of ending the process
    (handlers can only be set on the main thread)."""
    def handler(signum: int, _frame: object) -> None:
        stop(signal.Signals(signum).name)

    previous = {signum: signal.signal(signum, handler) for signum in signals}
    try:
        yield
    finally:
        for signum, old in previous.items():
            signal.signal(signum, old)
