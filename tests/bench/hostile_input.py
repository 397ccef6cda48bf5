"""The four 'Done when' faults of issue 9, sailed in lockstep, as a table for the README:

    PYTHONPATH=. python tests/bench/hostile_input.py

Per case: the first refusal event's delay after the first bad fix arrived, the fixes refused, the
largest |rudder command| from the fault to 60 s after it, the largest distance between estimate and
truth over the fault and 30 s after, and whether the route was completed. Beside it a run without
plausibility would be meaningless to time: the same faults before issue 9 sent the estimate 9 400 km
away and the rudder to its limit (the issue's own figures).
"""
from __future__ import annotations

import math
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pynmeagps import NMEAReader  # noqa: E402
from pynmeagps.nmeatypes_core import GET  # noqa: E402

from hil.config.mission import load_mission  # noqa: E402
from hil.run.lockstep import run_lockstep  # noqa: E402
from test_hostile_input import FAULT_START_S, _xy, altered_gga, epoch_s, events, replace_fixes, series  # noqa: E402


def cases():
    frame = load_mission().frame

    def jump(line):
        message = NMEAReader.parse(line, msgmode=GET)
        north, east = frame.to_local(message.lat, message.lon)
        lat, lon = frame.to_geodetic(north, east + 300.0)
        return altered_gga(line, lat=lat, lon=lon)
    return [("fixes 9 000 km away", 20.0, lambda line: altered_gga(line, lat=53.596 - 81.0),
             "dgps.refused.area"),
            ("a 300 m jump (starboard)", 3.0, jump, "dgps.refused.jump"),
            ("GGA quality 8", 20.0, lambda line: altered_gga(line, quality=8), "dgps.refused.quality"),
            ("latitude 90", 20.0, lambda line: altered_gga(line, lat=90.0), "dgps.refused.area")]


def main() -> None:
    print("| fault (from t = 150 s) | window | first event after the first bad fix | fixes refused "
          "| max \\|rudder\\| to +60 s | max \\|estimate − truth\\| | route |")
    print("|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for name, window_s, change, event_name in cases():
            wire, replaced = replace_fixes(window_s, change)
            result = run_lockstep(load_mission(), Path(tmp) / "run.mcap", sentence_filter=wire)
            path = result.log_path
            t0 = epoch_s(path)
            first = min(t - t0 for t, n, _, _ in events(path) if n == event_name)
            rudder = max(abs(r) for t, r in series(path, "/control", "rudder_cmd_deg")
                         if FAULT_START_S <= t - t0 <= FAULT_START_S + window_s + 60.0)
            truth = {round(t, 3): (x, y) for t, x, y in _xy(path, "/sim/truth")}
            error = max(math.dist((x, y), truth[round(t, 3)]) for t, x, y in _xy(path, "/estimate")
                        if FAULT_START_S <= t - t0 <= FAULT_START_S + window_s + 30.0)
            refused = sum(result.plausibility["dgps"]["refused"].values())
            print(f"| {name} | {window_s:g} s | {event_name} {first - min(replaced):.2f} s | "
                  f"{refused} of {len(replaced)} | {rudder:.1f}° | {error:.2f} m | "
                  f"{result.legs_completed}/{result.legs_total}"
                  f"{' finished' if result.finished else ''} |")


if __name__ == "__main__":
    main()
