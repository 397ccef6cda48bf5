"""ArduPilot Rover's own firmware (SITL) disarmed mid-run: the gateway stops, and sails on once it
is armed again. Needs the SITL binary in $ARDUPILOT_SITL (rover.parm and motorboat.parm beside it,
docs/hil.md) and a private network namespace (``unshare -n``): skipped without either, as the
project's tests must run where only the project is.

tests/sitl_disarm.py runs it all in the namespace (SITL, its observer on serial1, the stand-in
DGPS and gyro, ``hil run`` on serial0); this reads the run's MCAP log back with the mcap library.
Nothing asserts how fast anything ran.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from alarm_log import alarm_events, check_stop_episode, first, read_log
from hil.replay.gateway import load_recorded, replay_gateway

SITL = os.environ.get("ARDUPILOT_SITL")
SCRIPT = Path(__file__).with_name("sitl_disarm.py")


def _namespace_ok() -> bool:
    try:
        return subprocess.run(["unshare", "-n", "true"], capture_output=True, timeout=10).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        return False


pytestmark = [pytest.mark.realtime,
              pytest.mark.skipif(not (SITL and Path(SITL).is_file() and _namespace_ok()),
                                 reason="ArduPilot SITL not given ($ARDUPILOT_SITL) or no unshare -n")]


@pytest.fixture(scope="module")
def sitl_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sitl-disarm")
    env = dict(os.environ, PYTHONPATH=str(SCRIPT.parents[1]), MPLBACKEND="Agg")
    done = subprocess.run(["unshare", "-n", sys.executable, str(SCRIPT), str(out)], env=env,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    return out


def test_sitl_disarmed_mid_run_stops_the_gateway_until_armed_again(sitl_run):
    topics = read_log(sitl_run / "disarm.mcap")
    observer = json.loads((sitl_run / "sitl_disarm.json").read_text())
    changes = [armed for _, armed in observer["arming_changes"]]
    changes = changes[changes.index(True):]                   # SITL boots disarmed: armed first
    assert changes[:3] == [True, False, True]
    raised, cleared, _ = check_stop_episode(topics, "actuator.disarmed")
    assert raised / 1e9 >= observer["disarm_sent"] - 0.5      # epoch s: the log's clock and ours
    assert cleared / 1e9 >= observer["armed_again"] - 1.5     # the re-arm was asked until seen
    assert first(topics["/events"], "gateway.stop") > cleared
    assert [m for t, m in topics["/control"] if t > cleared + 1e9][-1]["propeller_cmd"] > 0.0


def test_the_sitl_run_replays_to_its_alarms_and_commands(sitl_run, tmp_path):
    log = sitl_run / "disarm.mcap"
    result = replay_gateway(load_recorded(log), tmp_path / "replayed.mcap")
    assert result.identical, (result.max_rudder_difference_deg, result.max_propeller_difference)
    assert alarm_events(read_log(result.log_path)["/events"]) == alarm_events(read_log(log)["/events"])
