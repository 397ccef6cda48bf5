"""The gateway against ArduPilot Rover's own firmware (SITL), not in the suite (issue 11, part 5).

    python tests/bench/sitl_rover.py [--json OUT.json]

The binary: ``$ARDUPILOT_SITL`` (default /work/shared/ardupilot-sitl/ardurover, with rover.parm and
motorboat.parm beside it; docs/hil.md says how to build one). The script re-runs itself in a private
network namespace (``unshare -n``: SITL binds its ports on all interfaces), brings loopback up, starts
SITL in a scratch directory, watches it as a second MAVLink client on serial1 (tcp 5762: servo outputs
and heartbeats stamped on arrival), sets ARMING_CHECK=0 and arms it in MANUAL, serves DGPS and gyro
with ``hil devices --only dgps,gyro`` and runs ``hil run`` against SITL's serial0 (tcp 5760):

1. a sweep: one step-trial run per (rudder, approach speed): 2 s approach (rudder 0) and a 4 s step
   at the rudder amplitude with the propeller at f(u); for the last second of each phase the command
   (/control), the PWM sent (/mavlink/out RC_CHANNELS_OVERRIDE) and the feedback (/actuators/state);
   the /actuators/state rate; from the run's end (its ``gateway.stop`` event), how long until the
   observer (SERVO_OUTPUT_RAW asked at 20 Hz on its own link) sees servo1 and servo3 at trim
   (1500 ± 3 µs);
2. disarm: the observer disarms SITL 2 s after the gateway's commands reach the outputs; the delay
   to the ``alarm.actuator.disarmed`` event (raised at the tick the link's alarm is observed);
3. link lost: a fresh SITL killed 2 s after the gateway's commands reach its outputs; the delay from
   the last heartbeat in /mavlink/in to ``mavlink.link_lost``.

Real-time figures measured on a shared 2-core machine under other helpers' load.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

os.environ["MAVLINK20"] = "1"
from mcap.reader import make_reader  # noqa: E402
from pymavlink import mavutil  # noqa: E402

SITL = os.environ.get("ARDUPILOT_SITL", "/work/shared/ardupilot-sitl/ardurover")
TRIM_US = 1500
SWEEP = [(-35.0, 1.2), (-20.0, 1.0), (-5.0, 0.8), (2.0, 0.6), (10.0, 0.4), (35.0, 0.3)]
LINK_TIMEOUT_S = 2.0

DEVICES = """[dgps]
endpoint = "udp://127.0.0.1:{dgps}"
allowed_senders = ["127.0.0.1"]
[gyro]
endpoint = "udp://127.0.0.1:{gyro}"
allowed_senders = ["127.0.0.1"]
[actuators]
endpoint = "tcp:127.0.0.1:5760"
vehicle = "ardupilot-rover"
link_timeout_s = {timeout}
feedback_rate_hz = 10.0
check_parameters = true
[actuators.calibration]
method = "rc_override"
rudder = {{ channel = 1, min_us = 1000, trim_us = 1500, max_us = 2000, dead_zone_us = 30 }}
throttle = {{ channel = 3, min_us = 1000, trim_us = 1500, max_us = 2000, dead_zone_us = 30 }}
rudder_output = {{ channel = 1, min_us = 1000, trim_us = 1500, max_us = 2000 }}
throttle_output = {{ channel = 3, min_us = 1000, trim_us = 1500, max_us = 2000 }}
[loop]
realtime_priority = 0
"""


def mission_text(amplitude_deg: float, speed_m_s: float) -> str:
    text = (ROOT / "hil/config/missions/silm-trial.toml").read_text()
    text = text.replace('kind = "zigzag"', 'kind = "step"')
    text = text.replace("amplitude_deg = 10.0", f"amplitude_deg = {abs(amplitude_deg)}")
    text = text.replace("first_to_starboard = true",
                        f"first_to_starboard = {'true' if amplitude_deg < 0 else 'false'}")
    text = text.replace("approach_speed_m_s = 0.5", f"approach_speed_m_s = {speed_m_s}")
    text = text.replace("approach_s = 30.0", "approach_s = 2.0")
    text = text.replace("duration_s = 600.0", "duration_s = 30.0")
    return text


class Observer(threading.Thread):
    """A second MAVLink client on SITL's serial1: servo outputs and heartbeats with epoch stamps."""

    def __init__(self) -> None:
        super().__init__(daemon=True)
        self.conn = mavutil.mavlink_connection("tcp:127.0.0.1:5762", source_system=254,
                                               source_component=190, retries=30)
        self.servo: list[tuple[float, int, int]] = []
        self.heartbeats: list[tuple[float, bool, int]] = []
        self.acks: list = []
        self.running = True
        self.ended: float | None = None

    def run(self) -> None:
        self.conn.handle_eof = self._eof          # pymavlink would print and retry in a loop
        self.conn.handle_disconnect = self._eof
        while self.running:
            try:
                msg = self.conn.recv_match(blocking=True, timeout=0.2)
            except Exception:  # noqa: BLE001 - SITL ended
                self.ended = time.time()
                return
            if msg is None:
                continue
            now = time.time()
            kind = msg.get_type()
            if kind == "SERVO_OUTPUT_RAW":
                self.servo.append((now, msg.servo1_raw, msg.servo3_raw))
            elif kind == "HEARTBEAT" and msg.get_srcSystem() == 1 and msg.get_srcComponent() == 1:
                self.heartbeats.append((now, bool(msg.base_mode & 128), msg.custom_mode))
            elif kind == "COMMAND_ACK":
                self.acks.append((now, msg.command, msg.result))

    def _eof(self) -> None:
        raise ConnectionResetError("SITL closed the observer's connection")

    def command(self, command: int, *params: float) -> None:
        values = list(params) + [0.0] * (7 - len(params))
        self.conn.mav.command_long_send(1, 1, command, 0, *values)

    def armed(self) -> bool | None:
        return self.heartbeats[-1][1] if self.heartbeats else None

    def arming_changes(self) -> list[tuple[float, bool]]:
        changes, last = [], None
        for t, armed, _mode in self.heartbeats:
            if armed != last:
                changes.append((round(t, 2), armed))
                last = armed
        return changes

    def ensure_armed(self, sitl: subprocess.Popen) -> None:
        if sitl.poll() is not None:
            raise RuntimeError(f"SITL ended (status {sitl.returncode})")
        deadline = time.time() + 10.0
        while not self.armed():
            self.command(400, 1.0)
            time.sleep(0.5)
            if time.time() > deadline:
                raise RuntimeError("SITL does not arm")


def read_log(path: Path) -> dict[str, list[tuple[float, dict]]]:
    topics: dict[str, list[tuple[float, dict]]] = {}
    with open(path, "rb") as stream:
        for _schema, channel, message in make_reader(stream).iter_messages():
            topics.setdefault(channel.topic, []).append((message.log_time / 1e9,
                                                          json.loads(message.data)))
    return topics


def hil_run(mission: Path, devices: Path, log: Path, duration_s: float) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    return subprocess.Popen([sys.executable, "-m", "hil.cli", "run", str(mission), "--devices",
                             str(devices), "--duration", str(duration_s), "--log", str(log),
                             "--no-plots", "--no-status", "--json"], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def events(topics, name: str) -> list[float]:
    return [t for t, m in topics.get("/events", []) if m.get("name") == name]


def window(records, start: float, end: float):
    return [m for t, m in records if start <= t <= end]


def mean(values):
    values = list(values)
    return sum(values) / len(values) if values else float("nan")


def sweep_case(topics, amplitude_deg: float) -> list[dict]:
    """The approach (rudder 0) and the step phase: last second of each, command → PWM → feedback."""
    control = topics["/control"]
    step_start = next(t for t, m in control if abs(m["rudder_cmd_deg"] - amplitude_deg) < 1e-6)
    approach_start = next(t for t, m in control if m["propeller_cmd"] > 0.0)
    end = step_start + 4.0
    rows = []
    for rudder, (_start, stop) in ((0.0, (approach_start, step_start)), (amplitude_deg,
                                                                      (step_start, end))):
        lo, hi = stop - 1.0, stop - 0.05
        commands = window(control, lo, hi)
        pwm = [m for m in window(topics["/mavlink/out"], lo, hi)
               if m["mavpackettype"] == "RC_CHANNELS_OVERRIDE"]
        state = window(topics["/actuators/state"], lo, hi)
        rows.append({"rudder_cmd_deg": rudder,
                     "propeller_cmd": round(mean(m["propeller_cmd"] for m in commands), 1),
                     "chan1_us": round(mean(m["chan1_raw"] for m in pwm), 1),
                     "chan3_us": round(mean(m["chan3_raw"] for m in pwm), 1),
                     "rudder_deg": round(mean(m["rudder_deg"] for m in state), 2),
                     "propeller": round(mean(m["propeller"] for m in state), 1)})
    return rows


def feedback_rate(topics) -> float:
    times = [t for t, _ in topics["/actuators/state"]]
    times = [t for t in times if t >= times[0] + 2.0]  # after the interval request took effect
    return (len(times) - 1) / (times[-1] - times[0])


def back_at_trim_s(observer: Observer, end_s: float) -> float | None:
    for t, servo1, servo3 in observer.servo:
        if t >= end_s and abs(servo1 - TRIM_US) <= 3 and abs(servo3 - TRIM_US) <= 3:
            return t - end_s
    return None


def start_sitl(scratch: Path) -> tuple[subprocess.Popen, Observer]:
    """SITL started, ready, ARMING_CHECK=0, armed in MANUAL; with its observer on serial1."""
    parms = Path(SITL).parent
    log = open(scratch / "sitl.log", "a")
    sitl = subprocess.Popen([SITL, "--model", "motorboat", "--home", "53.596,19.563,0,0",
                             "--defaults", f"{parms / 'rover.parm'},{parms / 'motorboat.parm'}",
                             "-I0", "--serial0", "tcp:0"], cwd=scratch, stdout=log,
                            stderr=subprocess.STDOUT)
    time.sleep(1.0)
    observer = Observer()
    observer.start()
    deadline = time.time() + 120
    while not (observer.heartbeats and observer.heartbeats[-1][2] != 16):
        if time.time() > deadline:
            raise RuntimeError("SITL did not become ready")
        time.sleep(0.2)
    observer.command(511, 36.0, 50000.0)   # SET_MESSAGE_INTERVAL: servo outputs at 20 Hz here
    observer.conn.mav.param_set_send(1, 1, b"ARMING_CHECK", 0, 6)
    time.sleep(0.3)
    observer.ensure_armed(sitl)
    return sitl, observer


def start_standins(devices: Path) -> subprocess.Popen:
    """The DGPS and gyro stand-ins of the devices file (``hil devices --only dgps,gyro``), until
    their stdin closes; given 3 s to open their ports."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    standins = subprocess.Popen([sys.executable, "-m", "hil.cli", "devices", "--devices",
                                 str(devices), "--only", "dgps,gyro", "--until-stdin-closes"],
                                cwd=ROOT, env=env, stdin=subprocess.PIPE,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(3.0)
    return standins


def stop_standins_and_sitl(standins: subprocess.Popen | None, sitl: subprocess.Popen) -> None:
    """Close the stand-ins (their stdin) and kill SITL, waiting for both."""
    if standins is not None:
        standins.stdin.close()
        standins.wait(30)
    if sitl.poll() is None:
        sitl.kill()
        sitl.wait()


def wait_for_commands(observer: Observer, run: subprocess.Popen, timeout_s: float = 120.0) -> None:
    """Until the gateway's propeller command shows on the servo outputs (it is connected)."""
    deadline = time.time() + timeout_s
    while not (observer.servo and observer.servo[-1][2] > TRIM_US + 10):
        if time.time() > deadline or run.poll() is not None:
            raise RuntimeError("the gateway's commands never reached SITL's outputs")
        time.sleep(0.05)


def inside(args: argparse.Namespace) -> dict:
    subprocess.run(["ip", "link", "set", "lo", "up"], check=True)
    scratch = Path(tempfile.mkdtemp(prefix="sitl-rover-"))
    result: dict = {"sitl": SITL, "load_average": os.getloadavg()}
    standins = None
    sitl, observer = start_sitl(scratch)
    try:
        devices = scratch / "sitl.devices.toml"
        devices.write_text(DEVICES.format(dgps=10610, gyro=10611, timeout=LINK_TIMEOUT_S))
        standins = start_standins(devices)
        rows, rates, trims, mismatches = [], [], [], []
        for i, (amplitude, speed) in enumerate(SWEEP):
            mission = scratch / f"step{i}.toml"
            mission.write_text(mission_text(amplitude, speed))
            log = scratch / f"step{i}.mcap"
            run = hil_run(mission, devices, log, 8.0)
            out, err = run.communicate(timeout=240)
            if run.returncode != 0:
                raise RuntimeError(f"hil run failed: {err[-2000:]}")
            time.sleep(1.5)
            topics = read_log(log)
            rows += sweep_case(topics, amplitude)
            rates.append(feedback_rate(topics))
            stop_s = events(topics, "gateway.stop")[0]
            trims.append(back_at_trim_s(observer, stop_s))
            mismatches += [m["message"] for _, m in topics["/events"]
                           if m["name"] == "mavlink.parameter_mismatch"]
            if i == 0:
                result["parameters_checked"] = [m["message"] for _, m in topics["/events"]
                                                if m["name"] == "mavlink.parameters_checked"]
            result.setdefault("alarms", []).extend(sorted({m["name"] for _, m in topics["/events"]
                                                           if m["name"].startswith("actuators.")}))
        result.update(sweep=rows, feedback_rate_hz=rates, back_at_trim_s=trims,
                      parameter_mismatches=mismatches)

        # disarm mid-run, 2 s after the gateway's commands reach the outputs
        observer.ensure_armed(sitl)
        mission = scratch / "step0.toml"
        log = scratch / "disarm.mcap"
        run = hil_run(mission, devices, log, 30.0)
        wait_for_commands(observer, run)
        time.sleep(2.0)
        disarmed_at = time.time()
        observer.command(400, 0.0, 21196.0)  # disarm (forced: it is moving)
        time.sleep(4.0)
        run.send_signal(signal.SIGINT)
        run.communicate(timeout=240)
        topics = read_log(log)
        alarm = [t for t in events(topics, "alarm.actuator.disarmed") if t >= disarmed_at - 0.5]
        result["disarm_alarm_s"] = round(alarm[0] - disarmed_at, 3) if alarm else None
        result["disarm_alarm_message"] = next((m["message"] for _, m in topics["/events"]
                                               if m["name"] == "alarm.actuator.disarmed"), None)
        result["disarm_throttle_after_us"] = [s3 for t, _, s3 in observer.servo
                                              if disarmed_at + 1.0 <= t <= disarmed_at + 3.0][-1:]
        result["arming_changes"] = observer.arming_changes()

        # link lost: a fresh SITL (serial0 of the first was seen to stop accepting after a forced
        # disarm on this loaded machine), killed mid-run
        observer.running = False
        sitl.kill()
        sitl.wait()
        sitl, observer = start_sitl(scratch)
        log = scratch / "killed.mcap"
        run = hil_run(mission, devices, log, 30.0)
        wait_for_commands(observer, run)
        time.sleep(2.0)
        observer.running = False
        killed_at = time.time()
        sitl.send_signal(signal.SIGKILL)
        sitl.wait()
        time.sleep(4.0)
        run.send_signal(signal.SIGINT)
        run.communicate(timeout=240)
        topics = read_log(log)
        heartbeats = [t for t, m in topics.get("/mavlink/in", []) if m["mavpackettype"] == "HEARTBEAT"
                      and t <= killed_at + 0.2]
        if not heartbeats:
            raise RuntimeError(f"no heartbeat in the link-lost run: {result}")
        lost = events(topics, "mavlink.link_lost")
        result["killed_after_last_heartbeat_s"] = round(killed_at - heartbeats[-1], 3)
        result["link_lost_after_last_heartbeat_s"] = (round(lost[0] - heartbeats[-1], 3)
                                                      if lost else None)
        result["link_timeout_s"] = LINK_TIMEOUT_S
        result["load_average_end"] = os.getloadavg()
    finally:
        stop_standins_and_sitl(standins, sitl)
    return result


def markdown(result: dict, propeller_range: float = 700.0) -> str:
    """The README's tables of one result."""
    lines = ["| rudder cmd (deg) | RC1 sent (µs) | rudder feedback (deg) | error (deg) | "
             "propeller cmd | RC3 sent (µs) | propeller feedback | error (% of range) |",
             "|---|---|---|---|---|---|---|---|"]
    for row in result["sweep"]:
        lines.append(f"| {row['rudder_cmd_deg']:+.1f} | {row['chan1_us']:.0f} | "
                     f"{row['rudder_deg']:+.2f} | {row['rudder_deg'] - row['rudder_cmd_deg']:+.2f} | "
                     f"{row['propeller_cmd']:.1f} | {row['chan3_us']:.0f} | {row['propeller']:.1f} | "
                     f"{100 * (row['propeller'] - row['propeller_cmd']) / propeller_range:+.2f} |")
    rates = result["feedback_rate_hz"]
    trims = [t for t in result["back_at_trim_s"] if t is not None]
    lines += ["", "| figure | measured | target |", "|---|---|---|",
              f"| `/actuators/state` rate (Hz), per run | {min(rates):.1f} … {max(rates):.1f} | ≥ 5 |",
              f"| servo1/servo3 at trim after the run's end (s) | {min(trims):.2f} … "
              f"{max(trims):.2f} ({len(trims)}/{len(result['back_at_trim_s'])} runs) | ≤ 1 |",
              f"| `alarm.actuator.disarmed` after the disarm (s) | {result['disarm_alarm_s']} | ≤ 2 |",
              f"| `mavlink.link_lost` after the last heartbeat (s) | "
              f"{result['link_lost_after_last_heartbeat_s']} (timeout {result['link_timeout_s']}) | "
              f"≤ {result['link_timeout_s'] + 0.3:g} |",
              f"| board parameters compared | {'; '.join(result['parameters_checked'])} | — |"]
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", help="write the figures to this file")
    parser.add_argument("--table-from", help="print the README tables of a --json file and exit")
    args = parser.parse_args()
    if args.table_from:
        print(markdown(json.loads(Path(args.table_from).read_text())))
        return 0
    if os.environ.get("SITL_ROVER_NAMESPACE") != "1":
        env = dict(os.environ, SITL_ROVER_NAMESPACE="1")
        return subprocess.call(["unshare", "-n", sys.executable, __file__, *sys.argv[1:]], env=env)
    result = inside(args)
    text = json.dumps(result, indent=1)
    print(text)
    print(markdown(result))
    if args.json:
        Path(args.json).write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
