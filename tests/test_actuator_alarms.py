"""The actuator link's own alarms in the alarm matrix, end to end: a real-time run (hil.run.boat) on
the stand-in devices (real ptys, the stand-in Rover over MAVLink on UDP loopback) whose vehicle is
disarmed mid-run, armed again, then switched out of MANUAL and back, as someone at the boat would.
The run's MCAP log, read back with the mcap library, must show each alarm raised, the gateway
stopping (on /control and in the RC overrides on the wire), the alarm clearing with the link's,
the acknowledgement the mission asks for, and the return to track control; replaying the log must
give the same alarms and actions at the same ticks and the same commands.

Nothing here asserts how fast anything ran; every wait has a deadline (tests/support.py).
"""
from __future__ import annotations

import socket

import pytest

from alarm_log import RUDDER_SETTLED_S, alarm_events, check_stop_episode, first, read_log
from hil.base.alarm_names import Alarm
from hil.config.devices import devices_toml, load_devices
from hil.config.mission import load_mission
from hil.replay.gateway import Observed, load_recorded, replay_gateway
from hil.run.boat import BoatRun
from hil.run.standins import plan_from_devices
from support import SHORT_LEG_MISSION, free_port, run_beside, standins_running, wait_run_time, wait_until

pytestmark = pytest.mark.realtime

ROVER_HOLD = 4        # an ArduPilot Rover mode that ignores RC overrides
MANUAL = 0
MISSION = SHORT_LEG_MISSION + "\n[failsafe]\nacknowledge = true\n"


@pytest.fixture(scope="module")
def disarmed_run(tmp_path_factory):
    """One real-time run: armed, disarmed, armed and acknowledged, HOLD, MANUAL and acknowledged."""
    workdir = tmp_path_factory.mktemp("actuator-alarms")
    (workdir / "m.toml").write_text(MISSION)
    mission = load_mission(workdir / "m.toml")
    devices_path = workdir / "devices.toml"
    devices_path.write_text(devices_toml(f"{workdir / 'dgps'}?baud=38400", f"{workdir / 'gyro'}?baud=38400",
                                         f"udpout:127.0.0.1:{free_port(socket.SOCK_DGRAM)}",
                                         realtime_priority=0))
    devices = load_devices(devices_path)
    with standins_running(mission, plan_from_devices(devices)) as standins:
        boat = BoatRun(mission, devices, workdir / "disarmed.mcap", mode="test")
        done: list[str] = []
        failure: list[BaseException] = []

        def operator() -> None:
            vehicle = standins.vehicle
            try:
                wait_until(lambda: boat.status().leg is not None and boat.status().mode == "normal",
                           "the gateway on track control")
                wait_run_time(boat, 2.0, "two seconds on track")
                for name, refuse, accept in (("actuator.disarmed", vehicle.disarm, vehicle.arm),
                                             ("actuator.wrong_mode", lambda: vehicle.set_mode(ROVER_HOLD),
                                              lambda: vehicle.set_mode(MANUAL))):
                    refuse()
                    wait_until(lambda: boat.status().mode == "stop", f"{name}: stop")
                    shown = boat.status().alarms   # the status line: the one name, once
                    assert shown.count(name) == 1 and not [a for a in shown if a.startswith("actuators.")]
                    # the rudder command back at midships at the gear's rate, overrides at trim sent
                    wait_run_time(boat, RUDDER_SETTLED_S + 0.4, f"{name}: the rudder settled")
                    accept()
                    wait_until(lambda: name not in boat.status().alarms, f"{name} cleared")
                    wait_until(lambda: boat.status().awaiting_ack,
                               f"{name}: awaiting the acknowledgement")
                    wait_run_time(boat, 0.5, f"{name}: still stopped, awaiting the acknowledgement")
                    boat.acknowledge("test operator")
                    wait_until(lambda: boat.status().mode == "normal", f"{name}: track control again")
                    wait_run_time(boat, 1.5, f"{name}: sailing again")
                    done.append(name)
            except BaseException as exc:  # noqa: BLE001 - reported by the fixture
                failure.append(exc)
            finally:
                boat.stop("test done")

        result = run_beside(boat, operator, 90.0)
    if failure:
        raise failure[0]
    assert done == ["actuator.disarmed", "actuator.wrong_mode"]
    return result.log_path


@pytest.mark.parametrize("name", ["actuator.disarmed", "actuator.wrong_mode"])
def test_the_vehicle_refusing_commands_stops_the_boat_until_it_takes_them_again(disarmed_run, name):
    topics = read_log(disarmed_run)
    events = topics["/events"]
    start = 0 if name == "actuator.disarmed" else first(events, "alarm.actuator.disarmed.cleared")
    raised, _, resumed = check_stop_episode(topics, name, start, acknowledge=True)
    message = next(m["message"] for t, m in events if t == raised and m["name"] == f"alarm.{name}")
    assert not [m["name"] for _, m in events if m["name"].startswith(("actuators.", "observed."))]
    assert ("disarmed" if name == "actuator.disarmed" else "needs MANUAL") in message
    after = [m for t, m in topics["/control"] if t > resumed + 1e9]
    assert after and after[-1]["propeller_cmd"] > 0.0              # sailing again


def test_replay_gives_the_runs_alarms_at_the_runs_ticks(disarmed_run, tmp_path):
    recorded = load_recorded(disarmed_run)
    assert any(isinstance(logged, Observed) and logged.alarm == Alarm.ACTUATOR_DISARMED
               for logged in recorded.observations)
    result = replay_gateway(recorded, tmp_path / "replayed.mcap")
    assert result.identical, (result.max_rudder_difference_deg, result.max_propeller_difference)
    run_alarms = alarm_events(read_log(disarmed_run)["/events"])
    replayed_alarms = alarm_events(read_log(result.log_path)["/events"])
    assert replayed_alarms == run_alarms
    assert ("alarm.actuator.wrong_mode" in [n for _, n, _ in run_alarms]
            and "failsafe.acknowledged" in [n for _, n, _ in run_alarms])
