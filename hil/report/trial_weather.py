"""Will a trial's rudder be enough in the mission's weather? (issue 21, part 7)

A zig-zag reverses only if the rudder left over after holding the weather's steady yaw moment can
still turn the boat past the switching angle. Before sailing, `hil trial` estimates the rudder that
holds the boat straight at the trial's speed in the mission's mean weather, from the plant model
(sim.blue_lady, sim.actuators, sim.environment): the steady state of sway and yaw with r = 0 at
surge speed U through the water,

    0 = v̇_r(U, v_r, δ),  0 = ṙ(U, v_r, δ)   with τ = rudder(δ, U) + wind(ψ, U, v_r) + yaw_moment_bias

solved for the drift v_r and the rudder δ (scipy fsolve), at headings across the zig-zag's
swing (base course ± (switch + 2°)); the largest |δ| is the steady rudder. Gusts, the wind's
wandering and the waves are zero-mean and left out; the mean current moves the boat but, uniform
as the plant has it, puts no moment on the hull (it enters only the wind's relative velocity).

The warning: the steady rudder is more than STEADY_RUDDER_FRACTION of the amplitude. Then the
rudder to one side is at most half the amplitude's net effect and the heading creeps there or not
at all. In silm-lake (yaw moment −225 N·m, 3.5 m/s wind from 305°, start heading north) the
steady rudder is 17.7° at 0.5 m/s, where no zig-zag of 10°, 15° or 20° reversed; 6.9° at
0.8 m/s, where a 10° zig-zag reversed only just (the heading peaked at the switching angle) and
15° and 20° reversed; 4.4° at 1.0 m/s, where 10°, 15° and 20° all reversed. A half of the
amplitude separates these cases.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

STEADY_RUDDER_FRACTION = 0.5
SWING_MARGIN_DEG = 2.0


@dataclass(frozen=True)
class SteadyRudder:
    """The rudder (deg, + turns the bow to port) that holds a straight course at speed_m_s and
    heading_deg, the drift v_r (m/s) it needs, and the weather's yaw moment there (N·m)."""
    rudder_deg: float
    drift_m_s: float
    yaw_moment_nm: float
    heading_deg: float
    speed_m_s: float


def steady_rudder(environment, speed_m_s: float, heading_deg: float, hull=None) -> SteadyRudder:
    """The steady straight-course rudder in the environment's mean weather (module docstring)."""
    from scipy.optimize import fsolve

    from sim.actuators import propulsion_forces
    from sim.blue_lady import BLUE_LADY, hull_terms, relative_accelerations

    hull = hull or BLUE_LADY
    terms = hull_terms(hull)
    psi = math.radians(heading_deg)
    c, s = math.cos(psi), math.sin(psi)
    current_n, current_e = environment.current_ned_m_s()
    u_c, v_c = c * current_n + s * current_e, -s * current_n + c * current_e

    def weather(v_r: float) -> tuple[float, float]:
        _, y, n = environment.wind_forces(psi, speed_m_s + u_c, v_r + v_c)
        return y, n + environment.yaw_moment_bias_nm

    def residual(x):
        v_r, rudder_rad = x
        _, y_rudder, n_rudder = propulsion_forces(rudder_rad, 0.0, speed_m_s)
        y_w, n_w = weather(v_r)
        _, dv, dr = relative_accelerations(terms, hull, speed_m_s, v_r, 0.0, 0.0,
                                           y_rudder + y_w, n_rudder + n_w)
        return [dv, dr]

    (v_r, rudder_rad), *_ = fsolve(residual, [0.0, 0.0], full_output=True)
    return SteadyRudder(math.degrees(rudder_rad), float(v_r), weather(v_r)[1], heading_deg, speed_m_s)


def trial_weather_warning(mission, settings) -> tuple[float, str | None]:
    """(steady rudder in deg, the warning or None) for a trial (hil.core.trials.TrialSettings)
    sailed in the mission's weather from its simulated start heading."""
    base = mission.sim.initial.psi_deg
    swing = (settings.switch_deg if settings.kind == "zigzag" else 0.0) + SWING_MARGIN_DEG
    headings = [base + swing * k / 4.0 for k in range(-4, 5)]
    worst = max((steady_rudder(mission.sim.environment, settings.approach_speed_m_s, h)
                 for h in headings), key=lambda sr: abs(sr.rudder_deg))
    needed = abs(worst.rudder_deg)
    if needed <= STEADY_RUDDER_FRACTION * settings.amplitude_deg:
        return needed, None
    return needed, (
        f"warning: the mission's weather needs {needed:.1f} deg of steady rudder at "
        f"{settings.approach_speed_m_s:g} m/s (heading {worst.heading_deg:.0f} deg, yaw moment "
        f"{worst.yaw_moment_nm:.0f} N m), more than {STEADY_RUDDER_FRACTION:.0%} of the trial's "
        f"{settings.amplitude_deg:g} deg amplitude: the zig-zag may not reverse (sail faster or "
        "with a larger amplitude)")
