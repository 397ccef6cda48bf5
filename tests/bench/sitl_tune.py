"""ArduPilot Rover's own tuning procedure, run on the real firmware with the Blue Lady plant (issue 23
part 3; docs/ardupilot.md "Tuning the firmware for the Blue Lady"). Not in the suite.

    ARDUPILOT_SITL=/path/to/ardurover python tests/bench/sitl_tune.py measure OUT.json
        [--parm FILE] [--ff F --p P --i I ...]
    ARDUPILOT_SITL=/path/to/ardurover python tests/bench/sitl_tune.py track OUT.json
        --route square|bundled [--parm FILE] [--wp-radius M]

``measure``: one session of the steps of ArduPilot's pages, in their order, on the parameter
files given (``--parm``, in order; blue-lady.parm without any):

1. *Tuning Speed and Throttle* — cruise: armed in MANUAL at a fixed throttle stick (RC3
   ``CRUISE_RC_US``, the plant's f(0.5 m/s) = 33 %) until the speed is steady (``CRUISE_HOLD_S``),
   then "Learn Cruise Speed" (auxiliary function 50, by MAV_CMD_DO_AUX_FUNCTION high for
   ``LEARN_S`` and low): CRUISE_SPEED and CRUISE_THROTTLE are read back;
2. *Tuning Turn Rate* — the turn rate at full steering: MANUAL, steering stick hard over (RC1
   2000), ``FULL_TURN_S``: the steady yaw rate (ACRO_TURN_RATE, ATC_STR_RAT_MAX), the lateral
   acceleration u·r (ATC_TURN_MAX_G) and u/r (TURN_RADIUS);
3. ACRO steps of the steering stick (half to starboard, then half to port, ``STEP_S`` each) with
   GCS_PID_MASK 1: desired against achieved turn rate (PID_TUNING) for each of the candidate gains
   (FF, P, I) given as ``--gains FF,P,I`` (repeatable), set by PARAM_SET between the steps;
   measured: the achieved rate's mean over the last third of each step over the desired, the time
   to 90 % of the desired, the overshoot.

``track``: a route in AUTO (tests/sitl_mission_session.py ``sail_auto``) and its track-keeping
from the plant's truth: per corner, the largest cross-track error to the outside of the turn on
the leg after it (m, the overshoot), and the mean |e_y| on straights. Writes OUT.json.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT))

from drivers.mavlink_mission import ACRO_MODE, MANUAL_MODE, MissionLink  # noqa: E402
from drivers.mavlink_transport import mavlink2  # noqa: E402
from hil.base.frames import cross_track_m, wrap_deg  # noqa: E402
from sim.sitl.outputs import BLUE_LADY_PARM  # noqa: E402
from sitl_mission_session import FRAME, ROUTES, Session, sail_auto  # noqa: E402

CRUISE_RC_US = 1685            # 33 % of 1500..2000 past the 30 µs dead zone: f(0.5 m/s)
CRUISE_HOLD_S, LEARN_S, FULL_TURN_S, STEP_S = 400.0, 10.0, 240.0, 240.0   # SITL seconds
LEARN_CRUISE = 50               # RCx_OPTION / aux function "Learn Cruise Speed"
WAIT_S = 1800.0                 # wall-clock bound of any one phase


class Rig:
    """A started session with its MissionLink, RC overrides resent while reading, PID_TUNING kept."""

    def __init__(self, session: Session) -> None:
        self.session = session
        self.rc = (1500, 1500)
        self.pid: list[dict] = []
        self.link = MissionLink(session.conn, observe=self._observe)
        self._next_rc = 0.0

    def _observe(self, msg) -> None:
        if msg.get_type() == "PID_TUNING" and msg.axis == mavlink2.PID_TUNING_STEER:
            self.pid.append({"t": self.session.sitl_s, "desired": msg.desired, "achieved": msg.achieved,
                             "ff": msg.FF, "p": msg.P, "i": msg.I})
        now = time.monotonic()
        if now >= self._next_rc:
            self._send_rc()
            self._next_rc = now + 0.1

    def _send_rc(self) -> None:
        steer, throttle = self.rc
        self.session.conn.mav.rc_channels_override_send(1, 1, steer, 65535, throttle, *[65535] * 5)

    def sail(self, seconds: float) -> None:
        """Read (and resend the RC override) until SITL time has advanced by ``seconds``."""
        end = self.session.sitl_s + seconds
        deadline = time.monotonic() + WAIT_S
        while self.session.sitl_s < end:
            if time.monotonic() > deadline:
                raise RuntimeError(f"{seconds} s of SITL time not reached in {WAIT_S} s")
            self.session.check("tuning")
            self._send_rc()
            self.link._read(time.monotonic() + 0.1)

    def parameter(self, name: str) -> float:
        """A parameter's value, read with PARAM_REQUEST_READ."""
        for _ in range(10):
            self.session.conn.mav.param_request_read_send(1, 1, name.encode(), -1)
            deadline = time.monotonic() + 2.0
            while time.monotonic() < deadline:
                msg = self.link._read(deadline)
                if msg is not None and msg.get_type() == "PARAM_VALUE" and msg.param_id == name:
                    return msg.param_value
        raise RuntimeError(f"no PARAM_VALUE for {name}")

    def truth_since(self, t_s: float) -> list[dict]:
        return [r for r in self.session.truth if r["t"] >= t_s]


def steady(records: list[dict], key: str, last_fraction: float = 1 / 3) -> float:
    """The mean of ``key`` over the last fraction of ``records``."""
    tail = records[int(len(records) * (1 - last_fraction)):]
    return sum(r[key] for r in tail) / len(tail)


def cruise_step(rig: Rig) -> dict:
    """Tuning Speed and Throttle: hold the throttle, Learn Cruise, read the two parameters back."""
    rig.rc = (1500, CRUISE_RC_US)
    start = rig.session.sitl_s
    rig.sail(CRUISE_HOLD_S)
    held = rig.truth_since(start + CRUISE_HOLD_S * 0.75)
    for position in (2.0, 0.0):            # switch high, then low: learning runs in between
        rig.session.conn.mav.command_long_send(1, 1, mavlink2.MAV_CMD_DO_AUX_FUNCTION, 0,
                                               LEARN_CRUISE, position, 0, 0, 0, 0, 0)
        rig.sail(LEARN_S)
    return {"throttle_rc_us": CRUISE_RC_US, "u_m_s": steady(held, "u", 1.0),
            "propeller": steady(held, "propeller_cmd", 1.0),
            "CRUISE_SPEED": rig.parameter("CRUISE_SPEED"),
            "CRUISE_THROTTLE": rig.parameter("CRUISE_THROTTLE"),
            "learned_text": [t for t in rig.link.statustext if "ruise" in t]}


def full_turn_step(rig: Rig) -> dict:
    """Full steering in MANUAL at cruise: the hull's largest turn rate, lateral acceleration, radius."""
    rig.rc = (2000, CRUISE_RC_US)
    start = rig.session.sitl_s
    rig.sail(FULL_TURN_S)
    turning = rig.truth_since(start + FULL_TURN_S * 0.5)
    rig.rc = (1000, CRUISE_RC_US)          # back the other way, so the next steps start near 0
    rig.sail(FULL_TURN_S * 0.4)
    rig.rc = (1500, CRUISE_RC_US)
    rig.sail(FULL_TURN_S * 0.4)
    r_deg_s, u_m_s = steady(turning, "r"), steady(turning, "u")
    lateral_m_s2 = u_m_s * math.radians(r_deg_s)
    return {"r_deg_s": r_deg_s, "u_m_s": u_m_s, "lateral_g": lateral_m_s2 / 9.80665,
            "turn_radius_m": u_m_s / math.radians(r_deg_s), "rudder_deg": steady(turning, "rudder_cmd")}


def rate_step(rig: Rig, gains: tuple[float, float, float], acro_rate_deg_s: float) -> list[dict]:
    """ACRO steering stick half over each way with these (FF, P, I): desired against achieved."""
    for name, value in zip(("ATC_STR_RAT_FF", "ATC_STR_RAT_P", "ATC_STR_RAT_I"), gains):
        rig.link.set_parameter(name, value)
    results = []
    for steer_us in (1765, 1235):          # half of the stick past the dead zone, each way
        rig.rc = (steer_us, CRUISE_RC_US)
        start = rig.session.sitl_s
        rig.sail(STEP_S)
        truth = rig.truth_since(start)
        desired = (0.5 if steer_us > 1500 else -0.5) * acro_rate_deg_s
        rates = [r["r"] * math.copysign(1.0, desired) for r in truth]
        reach = next((r["t"] - start for r, rate in zip(truth, rates) if rate >= 0.9 * abs(desired)), None)
        results.append({"ff": gains[0], "p": gains[1], "i": gains[2], "desired_deg_s": desired,
                        "achieved_ratio": steady(truth, "r") / desired, "t90_s": reach,
                        "overshoot_ratio": max(rates) / abs(desired),
                        "rudder_mean_deg": steady(truth, "rudder_cmd"), "u_m_s": steady(truth, "u")})
    return results


def measure(out: Path, parms: tuple[Path, ...], gain_sets: list[tuple[float, float, float]]) -> dict:
    session = Session(out.parent / f"{out.stem}-sitl", ROUTES["square"][1], 25.0, 400, parms)
    try:
        session.start()
        rig = Rig(session)
        session.request_streams()
        session.wait_for_ekf(rig.link)
        rig.link.set_parameter("GCS_PID_MASK", 1)
        rig.link.set_mode(MANUAL_MODE)
        rig.link.arm()
        result = {"cruise": cruise_step(rig)}
        result["full_turn"] = full_turn_step(rig)
        acro_rate = result["full_turn"]["r_deg_s"]
        rig.link.set_parameters({"ACRO_TURN_RATE": acro_rate, "ATC_STR_RAT_MAX": acro_rate})
        rig.link.set_mode(ACRO_MODE)
        result["rate_steps"] = [step for gains in gain_sets for step in rate_step(rig, gains, acro_rate)]
        result["statustext"] = rig.link.statustext[-40:]
        return result
    finally:
        session.stop()


def corner_overshoots(route, truth: list[dict]) -> list[dict]:
    """Per corner k (waypoint k between legs k − 1 and k), the largest cross-track error to the
    outside of the turn while the plant is on leg k's first half (m, ≥ 0), from the plant's truth
    and the route's geometry (the leg the plant is nearest along the route's order)."""
    corners = []
    for k in range(1, route.legs_total):
        turn = wrap_deg(route.leg_course_deg(k) - route.leg_course_deg(k - 1))
        start, course = route.waypoints_m[k], route.leg_course_deg(k)
        outside = []
        for r in truth:
            if r["leg"] != k:
                continue
            error = cross_track_m(r["north"], r["east"], *start, course)
            outside.append(-error if turn > 0 else error)   # a starboard turn overshoots to port
        corners.append({"waypoint": k, "turn_deg": turn,
                        "overshoot_m": max([0.0, *outside][:len(outside) // 2 + 1])})
    return corners


def straight_error(route, truth: list[dict]) -> float:
    """Mean |e_y| (m) over the second half of every leg (the straights after the turns)."""
    errors = []
    for k in range(route.legs_total):
        on_leg = [r for r in truth if r["leg"] == k]
        start, course = route.waypoints_m[k], route.leg_course_deg(k)
        errors += [abs(cross_track_m(r["north"], r["east"], *start, course))
                   for r in on_leg[len(on_leg) // 2:]]
    return sum(errors) / len(errors)


def track(out: Path, route_name: str, parms: tuple[Path, ...], wp_radius_m: float | None,
          max_sitl_s: float | None = None) -> dict:
    route, initial = ROUTES[route_name]
    if wp_radius_m is not None:
        route = type(route)(route.waypoints_m, (wp_radius_m,) * len(route.waypoints_m), route.leg_speeds_m_s)
    session = Session(out.parent / f"{out.stem}-sitl", initial, 25.0, 400, parms)
    try:
        session.start()
        nominal_s = sum(route.leg_length_m(k) / route.leg_speeds_m_s[k] for k in range(route.legs_total))
        sailed = sail_auto(session, route, max_sitl_s=max_sitl_s or 1.5 * nominal_s + 300.0)
    finally:
        session.stop()
    truth = [r for r in sailed["truth"] if r["leg"] >= 0]
    return {"route": route_name, "parms": [str(p) for p in parms],
            "wp_radius_m": min(route.acceptance_radii_m), "complete": sailed["complete"],
            "sailed_s": sailed["complete_at_s"] - sailed["auto_at_s"],
            "corners": corner_overshoots(route, truth),
            "straight_mean_abs_e_y_m": straight_error(route, truth),
            "truth": sailed["truth"][::10], "statustext": sailed["statustext"][-20:]}


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("what", choices=("measure", "track"))
    parser.add_argument("path", type=Path)
    parser.add_argument("--parm", type=Path, action="append", default=[])
    parser.add_argument("--gains", action="append", default=[], help="FF,P,I of one ACRO step pair")
    parser.add_argument("--route", choices=sorted(ROUTES), default="square")
    parser.add_argument("--wp-radius", type=float, default=None)
    parser.add_argument("--max-sitl-s", type=float, default=None, help="track: stop after this much AUTO")
    args = parser.parse_args(argv)
    parms = tuple(args.parm) or (BLUE_LADY_PARM,)
    if args.what == "measure":
        gain_sets = [tuple(float(v) for v in text.split(",")) for text in args.gains] or [(3.0, 0.2, 0.2)]
        result = measure(args.path, parms, gain_sets)
    else:
        result = track(args.path, args.route, parms, args.wp_radius, args.max_sitl_s)
    args.path.write_text(json.dumps(result, indent=1))
    print(json.dumps({k: v for k, v in result.items() if k not in ("truth",)}, indent=1))
    return 0


if __name__ == "__main__":
    assert FRAME is not None
    sys.exit(main(sys.argv[1:]))
