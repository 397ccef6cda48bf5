"""The fuzz harness of tests/bench/fuzz_inputs.py, run small: it finds nothing wrong with the
input paths, and it is able to see a refused input that changes state (a harness that cannot fail
would prove nothing). The 10^6-input runs and their figures are in the README."""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent / "bench"))

import fuzz_inputs  # noqa: E402


def test_nmea_path_refuses_hostile_lines_without_a_trace():
    figures = fuzz_inputs.fuzz_nmea(4000, seed=7)
    assert figures["uncaught_exceptions"] == 0, figures["first_tracebacks"]
    assert figures["state_mismatches"] == 0 and figures["state_checks"] >= 0
    assert figures["refused"] > 1000 and figures["accepted"] > 500
    assert set(figures["mutations"]) == set(fuzz_inputs.NMEA_MUTATIONS)


def test_nmea_harness_sees_a_refused_line_that_leaves_state(monkeypatch):
    """A decoder that keeps something from the lines it rejects must be caught."""
    import dataclasses

    from drivers.nmea import NmeaDecoder
    from hil.base.samples import Heading
    real = NmeaDecoder.decode

    def remembering(self, line, t_s):
        decoded = real(self, line, t_s)
        if decoded.error is not None:
            self.__dict__["rejections_seen"] = self.__dict__.get("rejections_seen", 0) + 1
        elif isinstance(decoded.sample, Heading):   # ... and lets it bias what it accepts
            sample = dataclasses.replace(decoded.sample, heading_deg=(
                decoded.sample.heading_deg + 1e-3 * self.__dict__.get("rejections_seen", 0)) % 360)
            decoded = decoded._replace(sample=sample)
        return decoded

    monkeypatch.setattr(NmeaDecoder, "decode", remembering)
    figures = fuzz_inputs.fuzz_nmea(3000, seed=7)
    assert figures["state_mismatches"] > 0


def test_mavlink_path_refuses_hostile_datagrams_without_a_trace():
    figures = fuzz_inputs.fuzz_mavlink(1500, seed=7)
    assert figures["uncaught_exceptions"] == 0, (figures["first_tracebacks"],
                                                 figures["thread_deaths"])
    assert figures["refused_that_changed_state"] == 0 and figures["feedback_with_wrong_value"] == 0
    assert figures["groups_all_refused"] > 5 and figures["groups_with_feedback"] > 5
    assert figures["markers_not_seen"] == 0
