"""One tick of the gateway, the same in every way to run it: lockstep (hil.run.lockstep), the
real-time run on devices (hil.run.boat) and replay (hil.replay.gateway). Only what delivers the
arrivals and what takes the command and the records differs between them.

A tick at t_s (run clock, s): every arrival of the interval (t_{k−1}, t_s], in the order the caller
hands them, goes through the intake (a sentence: decoded, logged raw, counted) or straight to the
step (an actuator feedback sample); the step runs once with the samples; the records come back in
the order they were made (each sentence's, then the step's, then the intake's /diagnostics and
no-fix event due after the step). The caller writes them and sends the command.

What a run observes outside the step (the link's alarms, overruns, acknowledgements) is handed to
the gateway (``Gateway.observe``, ``Gateway.acknowledge``) by the caller before the tick.
"""
from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping

from hil.base.samples import Sample
from hil.core.records import Record
from hil.core.step import Gateway, StepResult
from hil.run.intake import Intake

Sentence = tuple[float, str, bytes]
"""A sentence on its way to the gateway: (arrival time on the run clock, s; source port; bytes)."""

Framing = Callable[[], Mapping[str, Mapping[str, int]]]
"""The line readers' dropped-byte counts by source (hil.run.intake.Intake.after_tick's framing)."""


def run_tick(gateway: Gateway, intake: Intake, t_s: float, arrivals: Iterable[Sentence | Sample],
             *, diagnostics: bool = True, framing: Framing | None = None
             ) -> tuple[StepResult, list[Record]]:
    """Step the gateway at t_s (s) with the arrivals since the last tick; return the step's result
    and every record of the tick in the order made. Sentences (tuples) go through the intake, other
    samples (actuator feedback) straight to the step. diagnostics: add the intake's records due
    after the step (replay leaves them to the recorded run's log)."""
    samples: list[Sample] = []
    records: list[Record] = []
    receive = intake.receive
    for arrival in arrivals:
        if isinstance(arrival, tuple):
            t_arrival_s, source, line = arrival
            sample, sentence_records = receive(source, t_arrival_s, line)
            records += sentence_records
            if sample is not None:
                samples.append(sample)
        else:
            samples.append(arrival)
    result = gateway.step(t_s, samples)
    records += result.records
    if diagnostics:
        records += intake.after_tick(t_s, gateway.plausibility, framing)
    return result, records
