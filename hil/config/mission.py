"""Mission files (TOML): the route, the controller and its gains, the loop rate, and for the
simulator the sensors, wind, current and seed. docs/mission.md documents every field.

Waypoints are given in local metres (north_m, east_m) from the origin, or as lat_deg/lon_deg.
Every value is checked; a bad file raises hil.config.strict_toml.ConfigError naming file, field and reason.
"""
from __future__ import annotations

import dataclasses
import importlib.resources
import math
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Annotated, TypeVar

from hil.base.frames import LocalFrame, wrap_deg
from hil.base.ranges import Range
from hil.config.steering import steering_model
from hil.config.strict_toml import Table, dataclass_from_table, field_range, load_toml
from hil.core.alarms import FailsafeSettings  # the alarm limits live with the alarms; [failsafe]
from hil.core.controllers import LqgGains, PdpiGains, SpeedGains
from hil.core.ekf import EkfSettings
from hil.core.guidance import Route
from hil.core.plausibility import PlausibilitySettings
from hil.core.steering_model import SteeringModel
from hil.core.track_pilot import TrackPilotSettings
from hil.core.trials import TrialSettings
from sim.actuators import ActuatorConfig
from sim.environment import Environment
from sim.sensors import DgpsConfig, GyroConfig

T = TypeVar("T")

CONTROLLERS = ("lqg", "pdpi", "track-pilot", "ardupilot-auto")
"""ardupilot-auto: the firmware's own navigation in AUTO (only with the firmware in the loop,
hil.run.sitl_lockstep; the step estimates and is logged but does not steer)."""
FIRMWARE_CONTROLLERS = ("ardupilot-auto",)
ESTIMATORS = ("paper", "filterpy")
DEFAULT_MISSION = "silm-3leg"
LEG_SPEED_RANGE = Range(0.0, 2.0, "a leg is sailed at a speed above 0; the model tops about 1.2 m/s",
                        exclusive_minimum=True)


@dataclass(frozen=True)
class InitialState:
    """Where the simulated boat starts: local metres, heading deg, surge speed m/s."""
    north_m: Annotated[float, Range(-50_000.0, 50_000.0, "a lake: within 50 km of the origin")] = 0.0
    east_m: Annotated[float, Range(-50_000.0, 50_000.0, "a lake: within 50 km of the origin")] = 0.0
    psi_deg: Annotated[float, Range(-360.0, 360.0, "a heading")] = 0.0
    u_m_s: Annotated[float, Range(0.0, 2.0, "the model sails at most about 1.2 m/s")] = 0.0


@dataclass(frozen=True)
class EstimatorSettings:
    """The sensors' nominal update intervals (s): a stationary filter is designed for a rate."""
    position_interval_s: Annotated[float, Range(0.01, 10.0, "DGPS fixes come at 0.1 to 100 Hz")] = 0.5
    heading_interval_s: Annotated[float, Range(0.01, 10.0, "headings come at 0.1 to 100 Hz")] = 0.1


@dataclass(frozen=True)
class SimSettings:
    """Everything only the simulator needs."""
    seed: int = 1
    plant_step_s: float = 0.05  # RK4 step; the fastest plant pole is -0.2 1/s, sensors sample on a 0.1 s grid
    start_utc: datetime = datetime(2016, 6, 1, 10, 0, 0, tzinfo=UTC)
    initial: InitialState = InitialState()
    dgps: DgpsConfig = DgpsConfig()
    gyro: GyroConfig = GyroConfig()
    environment: Environment = Environment()
    actuators: ActuatorConfig = ActuatorConfig()


@dataclass(frozen=True)
class Mission:
    """A whole mission, validated. ``source_text`` is logged as MCAP metadata."""
    name: str
    origin_lat_deg: float
    origin_lon_deg: float
    route: Route
    rate_hz: float = 10.0
    controller: str = "lqg"
    estimator: str = "paper"
    estimator_settings: EstimatorSettings = EstimatorSettings()
    max_duration_s: float = 3600.0
    lqg: LqgGains = LqgGains()
    pdpi: PdpiGains = PdpiGains()
    speed: SpeedGains = SpeedGains()
    rudder_limit_deg: float = 35.0
    failsafe: FailsafeSettings = FailsafeSettings()
    plausibility: PlausibilitySettings = PlausibilitySettings()
    trial: TrialSettings | None = None
    sim: SimSettings = SimSettings()
    track_pilot: TrackPilotSettings = TrackPilotSettings()
    ekf: EkfSettings = EkfSettings()
    steering: SteeringModel = field(default_factory=steering_model)  # the track pilot's design model
    source_path: str = ""
    source_text: str = field(default="", repr=False)

    @property
    def frame(self) -> LocalFrame:
        return LocalFrame(self.origin_lat_deg, self.origin_lon_deg)

    def with_controller(self, controller: str) -> Mission:
        if controller not in CONTROLLERS:
            raise ValueError(f"controller must be one of {', '.join(CONTROLLERS)}, got {controller!r}")
        return dataclasses.replace(self, controller=controller)


def bundled_mission_path(name: str = DEFAULT_MISSION) -> Path:
    """Path of a mission shipped with the package (hil/config/missions/NAME.toml)."""
    return Path(str(importlib.resources.files("hil.config") / "missions" / f"{name}.toml"))


def load_mission(path: str | Path | None = None) -> Mission:
    """Read and validate a mission file (the bundled default when path is None; a bare name that is
    not a file names a bundled mission)."""
    path = Path(path) if path is not None else bundled_mission_path()
    if not path.exists() and path.suffix == "" and path.parent == Path("."):
        path = bundled_mission_path(path.name)  # a bundled mission by name: `hil sim silm-lake`
    data, text = load_toml(path)
    return mission_from_toml(data, text, path)


def mission_from_toml(data: dict, text: str, path: str | Path) -> Mission:
    """A mission from its parsed TOML table and source text, read as strictly as from a file
    (path names it in errors). A batch (hil.batch) builds each case's mission this way."""
    root = Table(data, path, "")
    mission = parse_mission(root, path)
    root.refuse_unknown()
    return dataclasses.replace(mission, source_path=str(path), source_text=text)


def parse_mission(root: Table, path: str | Path) -> Mission:
    head = root.table("mission")
    name = head.string("name", Path(path).stem)
    lat = head.number("origin_lat_deg", minimum=-89.9, maximum=89.9)
    lon = head.number("origin_lon_deg", minimum=-180.0, maximum=180.0)
    rate_hz = head.number("rate_hz", 10.0, minimum=1.0, maximum=100.0)
    controller = head.string("controller", "lqg", choices=CONTROLLERS)
    estimator = head.string("estimator", "paper", choices=ESTIMATORS)
    max_duration_s = head.number("max_duration_s", 3600.0, minimum=0.0, exclusive_minimum=True)
    rudder_limit_deg = head.number("rudder_limit_deg", 35.0, minimum=0.0, maximum=35.0,
                                   exclusive_minimum=True)
    head.refuse_unknown()
    route = _parse_route(root.table("route"), LocalFrame(lat, lon))
    sim = _parse_sim(root.table("sim"))
    track_pilot = _parse_checked(TrackPilotSettings, root.table("track_pilot"))
    return Mission(
        name=name, origin_lat_deg=lat, origin_lon_deg=lon, route=route, rate_hz=rate_hz,
        controller=controller, estimator=estimator, max_duration_s=max_duration_s,
        rudder_limit_deg=rudder_limit_deg,
        estimator_settings=dataclass_from_table(EstimatorSettings, root.table("estimator")),
        lqg=dataclass_from_table(LqgGains, root.table("lqg")),
        pdpi=dataclass_from_table(PdpiGains, root.table("pdpi")),
        speed=dataclass_from_table(SpeedGains, root.table("speed")),
        failsafe=_parse_checked(FailsafeSettings, root.table("failsafe")),
        plausibility=_parse_checked(PlausibilitySettings, root.table("plausibility")),
        trial=_parse_checked(TrialSettings, root.table("trial")) if root.has("trial") else None,
        sim=sim,
        track_pilot=track_pilot,
        ekf=dataclass_from_table(EkfSettings, root.table("ekf")),
        steering=steering_model(sim.actuators),
    )


def _parse_route(table: Table, frame: LocalFrame) -> Route:
    waypoints, radii = [], []
    for point in table.tables("waypoint"):
        if point.has("lat_deg") or point.has("lon_deg"):
            if point.has("north_m") or point.has("east_m"):
                raise point.error("lat_deg", "give either north_m/east_m or lat_deg/lon_deg, not both")
            north_m, east_m = frame.to_local(point.number("lat_deg", minimum=-90, maximum=90),
                                             point.number("lon_deg", minimum=-180, maximum=180))
            for name, value in (("north_m", north_m), ("east_m", east_m)):
                problem = field_range(InitialState, name).problem(value)
                if problem:
                    raise point.error("lat_deg", f"lies {value:.0f} m {name[:-2]} of the origin: "
                                                 f"{name} {problem}")
            waypoints.append((north_m, east_m))
        else:
            waypoints.append((point.number("north_m", within=field_range(InitialState, "north_m")),
                              point.number("east_m", within=field_range(InitialState, "east_m"))))
        radii.append(point.number("acceptance_radius_m", minimum=0.0, exclusive_minimum=True,
                                  maximum=1000.0))
        point.refuse_unknown()
    if len(waypoints) < 2:
        raise table.error("waypoint", f"a route needs at least 2 waypoints, got {len(waypoints)}")
    speeds = table.numbers("leg_speeds_m_s", within=LEG_SPEED_RANGE)
    if len(speeds) != len(waypoints) - 1:
        raise table.error("leg_speeds_m_s", f"needs one speed per leg ({len(waypoints) - 1}), "
                                            f"got {len(speeds)}")
    table.refuse_unknown()
    try:
        return Route(waypoints_m=tuple(waypoints), acceptance_radii_m=tuple(radii),
                     leg_speeds_m_s=tuple(speeds))
    except ValueError as exc:
        raise table.error("waypoint", str(exc)) from None


def _parse_checked(cls: type[T], table: Table) -> T:
    """A settings table whose fields are checked together (the class's problems(), each
    "field: reason"): the first problem is the file's error, at that field."""
    settings = dataclass_from_table(cls, table)
    problems = settings.problems()
    if problems:
        name, reason = problems[0].split(": ", 1)
        raise table.error(name, reason)
    return settings


def _parse_sim(table: Table) -> SimSettings:
    defaults = SimSettings()
    start = table.raw("start_utc", defaults.start_utc)
    if isinstance(start, str):
        try:
            start = datetime.fromisoformat(start)
        except ValueError:
            raise table.error("start_utc", f"must be an ISO 8601 date-time, got {start!r}") from None
    if not isinstance(start, datetime):
        raise table.error("start_utc", f"must be a date-time, got {start!r}")
    if start.tzinfo is None:
        start = start.replace(tzinfo=UTC)
    settings = SimSettings(
        seed=table.integer("seed", defaults.seed, minimum=0),
        plant_step_s=table.number("plant_step_s", defaults.plant_step_s, minimum=1e-4, maximum=0.1),
        start_utc=start,
        initial=dataclass_from_table(InitialState, table.table("initial")),
        dgps=dataclass_from_table(DgpsConfig, table.table("dgps")),
        gyro=dataclass_from_table(GyroConfig, table.table("gyro")),
        environment=dataclass_from_table(Environment, table.table("environment")),
        actuators=dataclass_from_table(ActuatorConfig, table.table("actuators")),
    )
    table.refuse_unknown()
    return settings


# -- checks that need the whole route (`hil mission check`) ----------------------------------
@dataclass(frozen=True)
class RouteProblem:
    """Something in a route the boat cannot sail as written: ``level`` "error" (the leg is not
    sailed at all) or "warning" (sailed, but not as drawn); ``text`` one line naming where."""
    level: str
    text: str


TURNING_CIRCLE_S = 600.0
"""How long the plant holds full rudder to reach its steady turn (the Blue Lady's yaw settles in a
few T ≈ 30 s; 600 s leaves no doubt)."""


def turning_radius_m(mission: Mission, speed_m_s: float) -> float:
    """The steady turning radius (m) of the simulated hull (sim.plant, the mission's actuators) at
    the mission's rudder limit, entered at speed_m_s with the propeller held at the setting that
    keeps that speed straight ahead: the plant's own turning-circle figure, speed over yaw rate in
    the steady turn. (The Blue Lady's is about 75 m at 35°, at any speed: its damping is quadratic.)"""
    from sim.plant import BlueLadyPlant, PlantState  # the plant itself only for this check

    step_s = 0.1
    propeller = BlueLadyPlant(actuators=mission.sim.actuators, step_s=step_s).steady_state_propeller(
        speed_m_s)
    plant = BlueLadyPlant(actuators=mission.sim.actuators, step_s=step_s,
                          initial=PlantState(u_m_s=speed_m_s, propeller=propeller))
    plant.set_command(mission.rudder_limit_deg, propeller)
    plant.advance(TURNING_CIRCLE_S)
    state = plant.state
    return math.hypot(state.u_m_s, state.v_m_s) / max(abs(state.r_rad_s), 1e-9)


def route_problems(mission: Mission) -> list[RouteProblem]:
    """What in the route cannot be sailed as written, in route order:

    - a leg at speed 0 (error; the reader refuses it, a Route built in code may not);
    - a leg no longer than the acceptance radius of the waypoint it leads to (error: guidance
      switches past it the moment it begins);
    - a turn the hull cannot make inside the circle: turning through Δψ on a circle of radius ρ
      (:func:`turning_radius_m` at the incoming leg's speed) tangent to both legs begins
      ρ·tan(|Δψ|/2) before the waypoint; beyond its acceptance radius the boat is still turning
      when guidance switches, and overshoots the next leg (warning);
    - a leg speed the propeller cannot hold at full ahead (warning: the boat sails it slower).
    """
    route = mission.route
    problems, radii = [], {}
    for leg in range(route.legs_total):
        speed, length = route.leg_speeds_m_s[leg], route.leg_length_m(leg)
        radius = route.acceptance_radii_m[leg + 1]
        if speed <= 0.0:
            problems.append(RouteProblem("error", f"leg {leg}: speed {speed:g} m/s: the boat never "
                                                  f"reaches waypoint {leg + 1}"))
        if length <= radius:
            problems.append(RouteProblem("error", f"leg {leg}: {length:.1f} m long, no longer than "
                                                  f"waypoint {leg + 1}'s acceptance radius {radius:g} "
                                                  "m: it is switched past as soon as it begins"))
        problems += _speed_problems(mission, leg, speed)
        if leg == 0 or speed <= 0.0:
            continue
        turn_deg = wrap_deg(route.leg_course_deg(leg) - route.leg_course_deg(leg - 1))
        incoming = route.leg_speeds_m_s[leg - 1] or speed
        rho = radii.setdefault(incoming, turning_radius_m(mission, incoming))
        needed_m = rho * math.tan(math.radians(abs(turn_deg)) / 2.0)
        circle = route.acceptance_radii_m[leg]
        if needed_m > circle:
            problems.append(RouteProblem(
                "warning", f"waypoint {leg}: a turn of {abs(turn_deg):.0f} deg at {incoming:g} m/s "
                           f"starts {needed_m:.0f} m before the waypoint (turning radius {rho:.0f} m "
                           f"at {mission.rudder_limit_deg:g} deg rudder), outside its {circle:g} m "
                           f"circle: the boat overshoots leg {leg}"))
    return problems


def _speed_problems(mission: Mission, leg: int, speed_m_s: float) -> list[RouteProblem]:
    """A leg speed beyond what the propeller holds at full ahead (sim.plant's speed map)."""
    from sim.plant import BlueLadyPlant

    needed = BlueLadyPlant(actuators=mission.sim.actuators).steady_state_propeller(speed_m_s)
    full = mission.sim.actuators.propeller_max
    if needed <= full:
        return []
    return [RouteProblem("warning", f"leg {leg}: {speed_m_s:g} m/s needs propeller {needed:.0f}, beyond "
                                    f"full ahead {full:g}: the boat sails it slower")]
