"""Sim-mode replay: a recorded mission re-simulated from its recorded initial state, and the simulated
track, heading and yaw rate compared with the recorded ones (model validation).

Initial state: the first /sim/truth record of a simulated log (the true state), else the first
/estimate record (what the gateway knew on the lake), with the rudder and propeller of the
/actuators/state record at or before it. Time runs from that record (t = 0 in the comparison).

Open loop: the recorded commands (/control, one per tick) drive the plant, each held until the
next tick (zero-order hold, as the lockstep simulator and the boat's loop apply them), and the
plant's actuators follow them (rate-limited rudder, propeller lag). Closed loop: the lockstep
simulator sails the recorded mission (or a changed one, e.g. the other controller) from the
recorded initial state, with the gateway in the loop and simulated sensors (hil.run.lockstep); only
the Blue Lady plant, since the simulated sensors need its full state.

Plants: ``blue-lady`` is the simulator's nonlinear model (sim.plant, with the mission's wind,
current and actuator settings). ``nomoto`` is a Nomoto steering model (sim.nomoto: first order
T r' + r = K (δ − δ0), or second order) driven by the rudder the plant's rudder servo makes of the
recorded command, with the *recorded surge* u(t) (interpolated from the reference topic) carrying
it along its heading: ẋ_north = u cos ψ, ẏ_east = u sin ψ. It has no sway (v = 0: the drift
angle in turns is ignored) and no current. Its parameters come from ``hil identify --json``
output (keys model, K, T and for nomoto2 T1, T2, T3; optional bias_deg) or, without a file, from
the simulator's linearization at the route's first leg speed (sim.linearize, eq. 34–38).

Comparison (against /estimate, and /sim/truth when the log has it), over the common time span, at
the reference's sample times (the simulated states are interpolated linearly onto them):
fit % (NRMSE) = 100 (1 − ‖y − ŷ‖ / ‖y − ȳ‖), the same measure as identification's fit; for the
track y is the stack of north and east (ȳ their means), its deviation the distance (m); heading is
unwrapped, its deviation wrapped to ±180°; and the largest and RMS deviation of each.
"""
from __future__ import annotations

import dataclasses
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hil.base.frames import wrap_deg
from hil.config.mission import InitialState, Mission
from hil.config.strict_toml import ConfigError
from hil.core.records import Record
from hil.log.loginfo import Progress, check_complete
from hil.log.mcaplog import LogError, McapLog, iter_log, read_metadata
from hil.log.runmeta import run_metadata
from hil.replay.gateway import recorded_mission
from hil.run.lockstep import run_lockstep, truth_record
from sim.actuators import ActuatorConfig
from sim.linearize import linearize_plant, nomoto_second_order
from sim.nomoto import NomotoFirstOrder, NomotoSecondOrder
from sim.plant import BlueLadyPlant, PlantState
from sim.truth import Truth

STATE_TOPICS = ("/sim/truth", "/estimate")
SIM_TOPICS = ("/control", "/actuators/state") + STATE_TOPICS
STATE_FIELDS = ("x_m", "y_m", "psi_deg", "u_m_s", "v_m_s", "r_deg_s")
PLANTS = ("blue-lady", "nomoto")
LOOPS = ("open", "closed")


@dataclass(frozen=True)
class RecordedSignals:
    """What a log holds for re-simulation, on the run clock (s): commands per tick, actual
    actuator states, and the recorded states by topic ({field: array}, "t_s" the times)."""
    path: Path
    mission: Mission
    epoch_ns: int
    tick_s: np.ndarray
    rudder_cmd_deg: np.ndarray
    propeller_cmd: np.ndarray
    actuator_t_s: np.ndarray
    actuator_rudder_deg: np.ndarray
    actuator_propeller: np.ndarray
    states: dict[str, dict[str, np.ndarray]]


def load_signals(path: str | Path, progress: Progress | None = None) -> RecordedSignals:
    """The commands, actuator states and states of a gateway log; LogError if it lacks them."""
    path = check_complete(path)
    metadata = read_metadata(path)
    mission = recorded_mission(path, metadata)
    epoch_ns = int(metadata.get("run", {}).get("epoch_ns", "0") or 0)
    rows: dict[str, list[tuple[int, dict]]] = {topic: [] for topic in SIM_TOPICS}
    for n, (topic, log_time_ns, _seq, message) in enumerate(iter_log(path, SIM_TOPICS)):
        rows[topic].append((log_time_ns, message))
        if progress is not None and n % 20000 == 0:
            progress(n, 0)
    if not rows["/control"]:
        raise LogError(f"{path}: no /control messages; nothing to re-simulate")
    if not rows["/estimate"] and not rows["/sim/truth"]:
        raise LogError(f"{path}: no /estimate or /sim/truth messages; no recorded track to compare")

    def times(items: list[tuple[int, dict]]) -> np.ndarray:
        return np.array([(t - epoch_ns) / 1e9 for t, _ in items])

    def column(items: list[tuple[int, dict]], name: str) -> np.ndarray:
        return np.array([m[name] for _, m in items], dtype=float)

    states = {topic: {"t_s": times(rows[topic]), **{f: column(rows[topic], f) for f in STATE_FIELDS}}
              for topic in STATE_TOPICS if rows[topic]}
    actuators = rows["/actuators/state"]
    return RecordedSignals(
        path=path, mission=mission, epoch_ns=epoch_ns, tick_s=times(rows["/control"]),
        rudder_cmd_deg=column(rows["/control"], "rudder_cmd_deg"),
        propeller_cmd=column(rows["/control"], "propeller_cmd"),
        actuator_t_s=times(actuators), actuator_rudder_deg=column(actuators, "rudder_deg"),
        actuator_propeller=column(actuators, "propeller"), states=states)


def initial_state(signals: RecordedSignals) -> tuple[float, PlantState, str]:
    """(t0 on the run clock, the recorded state then, the topic it came from)."""
    topic = "/sim/truth" if "/sim/truth" in signals.states else "/estimate"
    state = signals.states[topic]
    t0 = float(state["t_s"][0])
    rudder_deg, propeller = 0.0, float(signals.propeller_cmd[0])
    if signals.actuator_t_s.size:
        i = max(int(np.searchsorted(signals.actuator_t_s, t0 + 1e-9)) - 1, 0)
        rudder_deg, propeller = float(signals.actuator_rudder_deg[i]), float(signals.actuator_propeller[i])
    return t0, PlantState(north_m=float(state["x_m"][0]), east_m=float(state["y_m"][0]),
                          psi_rad=math.radians(float(state["psi_deg"][0])),
                          u_m_s=float(state["u_m_s"][0]), v_m_s=float(state["v_m_s"][0]),
                          r_rad_s=math.radians(float(state["r_deg_s"][0])),
                          rudder_deg=rudder_deg, propeller=propeller), topic


# -- the Nomoto plant ---------------------------------------------------------------------------
@dataclass(frozen=True)
class NomotoParameters:
    """A Nomoto model (sim.nomoto), its rudder bias δ0 (deg) and where the numbers came from."""
    model: NomotoFirstOrder | NomotoSecondOrder
    bias_deg: float = 0.0
    source: str = ""

    def to_json_dict(self) -> dict:
        out = {"model": "nomoto1" if isinstance(self.model, NomotoFirstOrder) else "nomoto2",
               **dataclasses.asdict(self.model), "bias_deg": self.bias_deg, "source": self.source}
        return out


def nomoto_from_json(path: str | Path) -> NomotoParameters:
    """Parameters from `hil identify --json` output: {"model": "nomoto1"|"nomoto2", "K", "T",
    "T1", "T2", "T3" (nomoto2), "bias_deg" (optional)}; K 1/s, time constants s."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(path, "", "no such file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(path, "", f"not a JSON file of Nomoto parameters ({exc})") from None
    if not isinstance(data, dict):
        raise ConfigError(path, "", "must be a JSON object with model, K, T")

    def number(key: str, positive: bool = True) -> float:
        value = data.get(key)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ConfigError(path, key, f"must be a finite number, got {value!r}")
        if positive and value <= 0:
            raise ConfigError(path, key, f"must be > 0, got {value}")
        return float(value)

    model_name = data.get("model", "nomoto1")
    gain = number("K", positive=False)
    if gain == 0.0:
        raise ConfigError(path, "K", "must not be 0 (the rudder would not steer)")
    bias = number("bias_deg", positive=False) if data.get("bias_deg") is not None else 0.0
    if model_name == "nomoto1":
        model = NomotoFirstOrder(gain, number("T"))
    elif model_name == "nomoto2":
        model = NomotoSecondOrder(gain, number("T1"), number("T2"), number("T3", positive=False))
    else:
        raise ConfigError(path, "model", f"must be nomoto1 or nomoto2, got {model_name!r}")
    return NomotoParameters(model, bias, str(path))


def linearized_nomoto(mission: Mission, order: int = 1) -> NomotoParameters:
    """The simulator's own Nomoto model at the first leg's speed (sim.linearize, eq. 34–38)."""
    u0 = mission.route.leg_speeds_m_s[0] or 0.5
    lin = linearize_plant(BlueLadyPlant(actuators=mission.sim.actuators), u0)
    gain, t1, t2, t3 = nomoto_second_order(lin.nu_jacobian[1:, 1:], lin.input_jacobian[1:, 0])
    model = (NomotoFirstOrder(gain, t1 + t2 - t3) if order == 1
             else NomotoSecondOrder(gain, t1, t2, t3))
    return NomotoParameters(model, 0.0, f"linearized simulator at u0 = {u0:g} m/s")


class NomotoPlant:
    """A Nomoto yaw model with the recorded surge: the same set_command/advance/truth interface as
    sim.plant.BlueLadyPlant (see the module docstring for the equations). RK4 at step_s on
    [north, east, model state (deg units, ψ last)], the rudder on the closed-form rate-limited
    trajectory of sim.plant and the propeller's first-order lag (reported only)."""

    def __init__(self, parameters: NomotoParameters, surge_t_s: np.ndarray, surge_m_s: np.ndarray,
                 actuators: ActuatorConfig, initial: PlantState, t_s: float,
                 step_s: float = 0.02) -> None:
        self.parameters, self.actuators, self.step_s = parameters, actuators, step_s
        self._a, self._b, self._c = parameters.model.state_space()
        self._surge_t, self._surge = np.asarray(surge_t_s), np.asarray(surge_m_s)
        self._t = t_s
        self._north, self._east = initial.north_m, initial.east_m
        self._x = parameters.model.state_from_outputs(math.degrees(initial.r_rad_s),
                                                      math.degrees(initial.psi_rad))
        self._rudder, self._propeller = initial.rudder_deg, initial.propeller
        self._rudder_target, self._propeller_target = self._rudder, self._propeller

    @property
    def t_s(self) -> float:
        return self._t

    def set_command(self, rudder_cmd_deg: float, propeller_cmd: float) -> None:
        limit = self.actuators.rudder_limit_deg
        self._rudder_target = min(max(rudder_cmd_deg, -limit), limit)
        self._propeller_target = min(max(propeller_cmd, self.actuators.propeller_min),
                                     self.actuators.propeller_max)

    def _surge_at(self, t_s: float) -> float:
        return float(np.interp(t_s, self._surge_t, self._surge))

    def _derivative(self, x: np.ndarray, rudder_deg: float, u_m_s: float) -> tuple[float, float, np.ndarray]:
        psi = math.radians(float(x[-1]))
        return (u_m_s * math.cos(psi), u_m_s * math.sin(psi),
                self._a @ x + self._b * (rudder_deg - self.parameters.bias_deg))

    def advance(self, duration_s: float) -> None:
        t_end = self._t + duration_s
        while self._t < t_end - 1e-12:
            h = min(self.step_s, t_end - self._t)
            self._step(h)
            self._t += h
        self._t = t_end

    def _step(self, h: float) -> None:
        rate = self.actuators.rudder_rate_deg_s
        error = self._rudder_target - self._rudder
        rudder_mid = self._rudder + min(max(error, -0.5 * rate * h), 0.5 * rate * h)
        rudder_end = self._rudder + min(max(error, -rate * h), rate * h)
        u0, um, u1 = self._surge_at(self._t), self._surge_at(self._t + h / 2), self._surge_at(self._t + h)
        x0 = self._x
        k1 = self._derivative(x0, self._rudder, u0)
        k2 = self._derivative(x0 + 0.5 * h * k1[2], rudder_mid, um)
        k3 = self._derivative(x0 + 0.5 * h * k2[2], rudder_mid, um)
        k4 = self._derivative(x0 + h * k3[2], rudder_end, u1)
        sixth = h / 6.0
        self._north += sixth * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        self._east += sixth * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        self._x = x0 + sixth * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
        self._rudder = rudder_end
        time_constant = self.actuators.propeller_time_constant_s
        decay = math.exp(-h / time_constant) if time_constant > 0 else 0.0
        self._propeller = self._propeller_target + (self._propeller - self._propeller_target) * decay

    def truth(self) -> Truth:
        r_deg_s = float(self._c[0] @ self._x)
        psi_deg = wrap_deg(float(self._x[-1]))
        u = self._surge_at(self._t)
        return Truth(t_s=self._t, north_m=self._north, east_m=self._east, psi_deg=psi_deg, u_m_s=u,
                     v_m_s=0.0, r_deg_s=r_deg_s, speed_over_ground_m_s=abs(u),
                     course_over_ground_deg=psi_deg, rudder_deg=self._rudder,
                     propeller=self._propeller)


# -- comparison ---------------------------------------------------------------------------------
def fit_percent(measured: np.ndarray, simulated: np.ndarray) -> float:
    """NRMSE fit 100 (1 − ‖y − ŷ‖ / ‖y − ȳ‖) in %; rows of a 2-D y are stacked (track)."""
    measured, simulated = np.atleast_1d(measured), np.atleast_1d(simulated)
    spread = float(np.linalg.norm(measured - measured.mean(axis=0)))
    if spread == 0.0:
        return 100.0 if np.array_equal(measured, simulated) else -math.inf
    return 100.0 * (1.0 - float(np.linalg.norm(measured - simulated)) / spread)


def _unwrap_deg(angle_deg: np.ndarray) -> np.ndarray:
    return np.degrees(np.unwrap(np.radians(angle_deg)))


def compare_tracks(simulated: dict[str, np.ndarray], reference: dict[str, np.ndarray]) -> dict:
    """Fit % and largest / RMS deviation of track (m), heading (deg) and yaw rate (deg/s) of the
    simulated states against the reference, at the reference times within the common span."""
    t_ref = reference["t_s"]
    inside = (t_ref >= simulated["t_s"][0] - 1e-9) & (t_ref <= simulated["t_s"][-1] + 1e-9)
    if inside.sum() < 2:
        raise LogError("the re-simulation and the recording do not overlap in time")
    t = t_ref[inside]

    def sim(name: str, angle: bool = False) -> np.ndarray:
        values = _unwrap_deg(simulated[name]) if angle else simulated[name]
        return np.interp(t, simulated["t_s"], values)

    ref_track = np.column_stack([reference["x_m"][inside], reference["y_m"][inside]])
    sim_track = np.column_stack([sim("x_m"), sim("y_m")])
    distance = np.linalg.norm(ref_track - sim_track, axis=1)
    ref_psi = _unwrap_deg(reference["psi_deg"][inside])
    sim_psi = sim("psi_deg", angle=True)
    sim_psi += 360.0 * np.round((ref_psi[0] - sim_psi[0]) / 360.0)  # same turn count at the start
    heading_dev = (sim_psi - ref_psi + 180.0) % 360.0 - 180.0
    rate_dev = sim("r_deg_s") - reference["r_deg_s"][inside]

    def stats(fit: float, deviation: np.ndarray, unit: str) -> dict:
        return {"fit_percent": fit, f"max_deviation_{unit}": float(np.max(np.abs(deviation))),
                f"rms_deviation_{unit}": float(np.sqrt(np.mean(deviation ** 2)))}

    return {"samples": int(t.size), "span_s": [float(t[0]), float(t[-1])],
            "track": stats(fit_percent(ref_track, sim_track), distance, "m"),
            "heading": stats(fit_percent(ref_psi, sim_psi), heading_dev, "deg"),
            "yaw_rate": stats(fit_percent(reference["r_deg_s"][inside], sim("r_deg_s")), rate_dev,
                              "deg_s")}


# -- the replay ---------------------------------------------------------------------------------
@dataclass
class SimReplayResult:
    log_path: Path
    loop: str
    plant: str
    reference_topic: str
    t0_s: float
    sim_seconds: float
    wall_seconds: float
    comparison: dict[str, dict]
    simulated: dict[str, np.ndarray] = field(repr=False)
    nomoto: dict | None = None
    plots: list[str] = field(default_factory=list)

    def to_json_dict(self) -> dict:
        return {"log": str(self.log_path), "mode": "sim", "loop": self.loop, "plant": self.plant,
                "initial_state_from": self.reference_topic, "t0_s": self.t0_s,
                "sim_seconds": self.sim_seconds, "wall_seconds": self.wall_seconds,
                "nomoto": self.nomoto, "comparison": self.comparison, "plots": self.plots}


def _states_from_truths(truths: list[Truth], t0_s: float) -> dict[str, np.ndarray]:
    return {"t_s": np.array([s.t_s for s in truths]) + t0_s,
            "x_m": np.array([s.north_m for s in truths]), "y_m": np.array([s.east_m for s in truths]),
            "psi_deg": np.array([s.psi_deg for s in truths]), "u_m_s": np.array([s.u_m_s for s in truths]),
            "v_m_s": np.array([s.v_m_s for s in truths]), "r_deg_s": np.array([s.r_deg_s for s in truths])}


def _open_loop(signals: RecordedSignals, plant, t0_s: float, out_path: Path, mission: Mission,
               progress: Progress | None) -> dict[str, np.ndarray]:
    """Drive the plant with the recorded commands from t0; the plant's clock starts at 0."""
    first = int(np.searchsorted(signals.tick_s, t0_s - 1e-9))
    ticks = signals.tick_s[first:] - t0_s
    truths = [plant.truth()]
    with McapLog(out_path, run_metadata(mission, "replay-sim-open", signals.epoch_ns),
                 epoch_ns=signals.epoch_ns) as log:
        # first: the log is written in log-time order (hil/log/mcaplog.py), and this is at t = 0
        log.write_record(Record("/replay/source", 0.0, {"log": str(signals.path)}))
        for k in range(ticks.size):
            rudder, propeller = signals.rudder_cmd_deg[first + k], signals.propeller_cmd[first + k]
            log.write_record(Record("/control", t0_s + ticks[k], {
                "controller": "recorded", "rudder_cmd_deg": float(rudder),
                "propeller_cmd": float(propeller)}))
            truth = truths[-1]
            log.write_record(truth_record(dataclasses.replace(truth, t_s=t0_s + truth.t_s)))
            if k + 1 == ticks.size:
                break
            plant.set_command(rudder, propeller)
            plant.advance(ticks[k + 1] - plant.t_s)
            truths.append(plant.truth())
            if progress is not None and k % 1000 == 0:
                progress(k, ticks.size)
    return _states_from_truths(truths, t0_s)


def _closed_loop(signals: RecordedSignals, mission: Mission, t0_s: float, initial: PlantState,
                 out_path: Path) -> dict[str, np.ndarray]:
    """The lockstep simulator from the recorded initial state (its v, r start at rest)."""
    start = InitialState(north_m=initial.north_m, east_m=initial.east_m,
                         psi_deg=math.degrees(initial.psi_rad), u_m_s=initial.u_m_s)
    mission = dataclasses.replace(mission, sim=dataclasses.replace(mission.sim, initial=start))
    duration_s = float(signals.tick_s[-1] - t0_s)
    run_lockstep(mission, out_path, duration_s=max(duration_s, 1.0 / mission.rate_hz))
    rows = [(t, m) for _, t, _, m in iter_log(out_path, ["/sim/truth"])]
    epoch_ns = round(mission.sim.start_utc.timestamp() * 1e9)
    states = {"t_s": np.array([(t - epoch_ns) / 1e9 for t, _ in rows]) + t0_s}
    states.update({f: np.array([m[f] for _, m in rows]) for f in STATE_FIELDS})
    return states


def replay_sim(signals: RecordedSignals, out_path: str | Path, loop: str = "open",
               plant: str = "blue-lady", mission: Mission | None = None,
               nomoto: NomotoParameters | None = None, plots: bool = True,
               progress: Progress | None = None) -> SimReplayResult:
    """Re-simulate the recorded run (see the module docstring) and compare it with the recording.

    mission: the configuration to use (default the recorded one): its controller and gains in
    closed loop, its [sim] plant settings (wind, current, actuators, plant step) in either loop.
    nomoto: the Nomoto model for plant="nomoto" (default: the simulator's linearization)."""
    if loop not in LOOPS:
        raise ValueError(f"loop must be one of {LOOPS}, got {loop!r}")
    if plant not in PLANTS:
        raise ValueError(f"plant must be one of {PLANTS}, got {plant!r}")
    if loop == "closed" and plant != "blue-lady":
        raise LogError("closed-loop re-simulation runs on the blue-lady plant only (the simulated "
                       "sensors need sway and the plant's own surge); use --loop open with nomoto")
    out_path = Path(out_path)
    wall_start = time.perf_counter()
    t0_s, initial, topic = initial_state(signals)
    settings = (mission or signals.mission).sim  # the plant's wind, current, actuators
    nomoto_json = None
    if loop == "closed":
        simulated = _closed_loop(signals, mission or signals.mission, t0_s, initial, out_path)
        label = "blue-lady"
    elif plant == "blue-lady":
        model = BlueLadyPlant(actuators=settings.actuators, environment=settings.environment,
                              step_s=settings.plant_step_s, initial=initial)
        simulated = _open_loop(signals, model, t0_s, out_path, signals.mission, progress)
        label = "blue-lady"
    else:
        nomoto = nomoto or linearized_nomoto(signals.mission)
        surge = signals.states[topic]
        model = NomotoPlant(nomoto, surge["t_s"] - t0_s, surge["u_m_s"], settings.actuators, initial,
                            0.0, settings.plant_step_s)
        simulated = _open_loop(signals, model, t0_s, out_path, signals.mission, progress)
        nomoto_json = nomoto.to_json_dict()
        label = nomoto_json["model"]
    comparison = {name.strip("/").replace("sim/", ""): compare_tracks(simulated, state)
                  for name, state in signals.states.items()}
    result = SimReplayResult(log_path=out_path, loop=loop, plant=label, reference_topic=topic,
                             t0_s=t0_s, sim_seconds=float(simulated["t_s"][-1] - simulated["t_s"][0]),
                             wall_seconds=time.perf_counter() - wall_start, comparison=comparison,
                             simulated=simulated, nomoto=nomoto_json)
    if plots:
        result.plots = [str(plot_comparison(signals, result, out_path.with_suffix(".png")))]
    return result


def plot_comparison(signals: RecordedSignals, result: SimReplayResult, path: Path) -> Path:
    """Map of the tracks, and heading, yaw rate and track deviation against time."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sim = result.simulated
    fig = plt.figure(figsize=(12, 9))
    grid = fig.add_gridspec(3, 2, width_ratios=(1.0, 1.3))
    ax_map = fig.add_subplot(grid[:, 0])
    axes = [fig.add_subplot(grid[i, 1]) for i in range(3)]
    styles = {"/estimate": ("tab:blue", "recorded estimate"), "/sim/truth": ("tab:green", "recorded truth")}
    for topic, state in signals.states.items():
        color, label = styles[topic]
        ax_map.plot(state["y_m"], state["x_m"], color=color, lw=1.0, label=label)
        axes[0].plot(state["t_s"], _unwrap_deg(state["psi_deg"]), color=color, lw=0.8, label=label)
        axes[1].plot(state["t_s"], state["r_deg_s"], color=color, lw=0.8, label=label)
        keep = (state["t_s"] >= sim["t_s"][0]) & (state["t_s"] <= sim["t_s"][-1])
        t = state["t_s"][keep]
        gap = np.hypot(np.interp(t, sim["t_s"], sim["x_m"]) - state["x_m"][keep],
                       np.interp(t, sim["t_s"], sim["y_m"]) - state["y_m"][keep])
        axes[2].plot(t, gap, color=color, lw=0.8, label=f"vs {label}")
    name = f"re-simulated ({result.loop} loop, {result.plant})"
    ax_map.plot(sim["y_m"], sim["x_m"], "--", color="tab:red", lw=1.0, label=name)
    axes[0].plot(sim["t_s"], _unwrap_deg(sim["psi_deg"]), "--", color="tab:red", lw=0.8, label=name)
    axes[1].plot(sim["t_s"], sim["r_deg_s"], "--", color="tab:red", lw=0.8, label=name)
    ax_map.set_xlabel("east y (m)")
    ax_map.set_ylabel("north x (m)")
    ax_map.set_aspect("equal", adjustable="datalim")
    ax_map.legend(loc="best", fontsize=8)
    for ax, label in zip(axes, ("heading ψ, unwrapped (deg)", "yaw rate r (deg/s)", "track deviation (m)")):
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=7)
    axes[2].set_xlabel("time (s)")
    fig.suptitle(f"{signals.mission.name}: {signals.path.name} re-simulated")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
