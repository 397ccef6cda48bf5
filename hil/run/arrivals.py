"""What reaches the real-time run between two ticks: the lines the readers stamp on the run clock
and the actuator link's newest feedback, handed to the tick whose interval holds their stamp.

The tick rule (hil.replay.gateway applies the same to the log): tick k at t_k takes every line
stamped in (t_{k−1}, t_k] and the newest feedback stamped in it; a line stamped later waits for the
next tick. A line or feedback whose stamp is not after t_{k−1} although it arrived only after tick
k−1 drained the inbox (a race of microseconds between a driver's thread and the loop) is re-stamped
1 ns after t_{k−1} and counted (``restamped``), so the rule holds without exception.
"""
from __future__ import annotations

from collections import deque
from collections.abc import Callable

from hil.base.samples import ActuatorState
from hil.core.records import quantize_s
from hil.run.tick import Sentence


def after(t_s: float) -> float:
    """The first whole nanosecond after a quantized run-clock time."""
    return (round(t_s * 1e9) + 1) / 1e9


class Arrivals:
    """The inbox between the drivers' threads and the loop's. Lines come in on any thread through
    :meth:`line_sink`; :meth:`take` runs on the loop's thread, once a tick."""

    def __init__(self) -> None:
        self._inbox: deque[Sentence] = deque()
        self._pending: list[Sentence] = []  # stamped after the tick that drained them
        self.last_tick_s = -1.0
        self.last_state: ActuatorState | None = None  # the feedback last handed to a tick
        self.restamped = 0

    def line_sink(self, source: str) -> Callable[[float, bytes], None]:
        """The callback a reader of source hands each line to, with its stamp (s, run clock)."""
        inbox = self._inbox

        def on_line(t_s: float, line: bytes) -> None:
            inbox.append((quantize_s(t_s), source, line))  # deque.append is atomic
        return on_line

    def take(self, t_tick: float, state: ActuatorState | None) -> list[Sentence | ActuatorState]:
        """The lines of the tick at t_tick (s) in arrival order, then the feedback state (the
        link's newest) if it is new and stamped by then."""
        arrivals: list[Sentence | ActuatorState] = self._lines(t_tick)
        feedback = self._feedback(t_tick, state)
        if feedback is not None:
            arrivals.append(feedback)
        self.last_tick_s = t_tick
        return arrivals

    def _lines(self, t_tick: float) -> list[Sentence | ActuatorState]:
        floor = self.last_tick_s
        inbox, fresh = self._inbox, []
        while inbox:
            t_s, source, line = inbox.popleft()
            if t_s <= floor:
                t_s = after(floor)
                self.restamped += 1
            fresh.append((t_s, source, line))
        due: list[Sentence | ActuatorState] = []
        waiting = []
        for sentence in self._pending + fresh:
            (waiting if sentence[0] > t_tick else due).append(sentence)
        self._pending = waiting
        return due

    def _feedback(self, t_tick: float, state: ActuatorState | None) -> ActuatorState | None:
        if state is None or state is self.last_state:
            return None
        t_s = quantize_s(state.t_s)
        if t_s <= self.last_tick_s:
            t_s = after(self.last_tick_s)
            self.restamped += 1
        if t_s > t_tick:
            return None
        self.last_state = state
        return ActuatorState(t_s, state.rudder_deg, state.propeller)
