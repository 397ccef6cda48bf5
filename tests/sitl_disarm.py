"""A `hil run` against ArduPilot Rover SITL disarmed mid-run and armed again (for
tests/test_sitl_alarms.py, which runs it in a private network namespace: SITL binds its ports on all
interfaces).

    unshare -n python tests/sitl_disarm.py OUTDIR      # ARDUPILOT_SITL=/path/to/ardurover

SITL is started, watched and armed in MANUAL by tests/bench/sitl_rover.py's own pieces (its observer
on serial1, tcp 5762); the DGPS and gyro are the stand-ins (``hil devices --only dgps,gyro``); the
gateway is ``hil run`` on serial0 (tcp 5760) with the short-leg mission. Once the gateway's
propeller command shows on SITL's outputs, the observer disarms SITL (MAV_CMD_COMPONENT_ARM_DISARM,
forced: it is moving), waits until its heartbeats say disarmed and then ``HOLD_DISARMED_S``, arms it
again, and ``hil run`` is stopped with SIGINT ``AFTER_ARMED_S`` later. Writes OUTDIR/disarm.mcap and
OUTDIR/sitl_disarm.json (the observer's arming changes, epoch s). Exit status 0 when all went.
"""
from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

from bench.sitl_rover import (
    DEVICES,
    hil_run,
    start_sitl,
    start_standins,
    stop_standins_and_sitl,
    wait_for_commands,
)
from support import SHORT_LEG_MISSION

MAV_CMD_COMPONENT_ARM_DISARM = 400
FORCE = 21196.0          # ArduPilot's magic number: disarm even while moving
HOLD_DISARMED_S = 4.0
AFTER_ARMED_S = 5.0


def main(outdir: Path) -> int:
    subprocess.run(["ip", "link", "set", "lo", "up"], check=True)
    scratch = outdir / "sitl"
    scratch.mkdir(parents=True, exist_ok=True)
    sitl, observer = start_sitl(scratch)
    standins = run = None
    try:
        devices = outdir / "sitl.devices.toml"
        devices.write_text(DEVICES.format(dgps=10610, gyro=10611, timeout=2.0))
        mission = outdir / "short-leg.toml"
        mission.write_text(SHORT_LEG_MISSION)
        standins = start_standins(devices)
        run = hil_run(mission, devices, outdir / "disarm.mcap", 120.0)
        wait_for_commands(observer, run)
        time.sleep(2.0)
        disarmed_at = time.time()
        deadline = disarmed_at + 20.0
        while observer.armed():
            observer.command(MAV_CMD_COMPONENT_ARM_DISARM, 0.0, FORCE)
            time.sleep(0.5)
            if time.time() > deadline:
                raise RuntimeError("SITL does not disarm")
        time.sleep(HOLD_DISARMED_S)
        observer.ensure_armed(sitl)
        armed_at = time.time()
        time.sleep(AFTER_ARMED_S)
        run.send_signal(signal.SIGINT)
        _, err = run.communicate(timeout=120)
        if run.returncode not in (0, 130):  # 130: stopped by SIGINT, as asked
            raise RuntimeError(f"hil run failed ({run.returncode}): {err[-2000:]}")
        (outdir / "sitl_disarm.json").write_text(json.dumps({
            "disarm_sent": disarmed_at, "armed_again": armed_at,
            "arming_changes": observer.arming_changes()}))
    finally:
        observer.running = False
        if run is not None and run.poll() is None:
            run.kill()
            run.wait()
        stop_standins_and_sitl(standins, sitl)
    return 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1])))
