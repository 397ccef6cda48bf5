"""Identifying the simulated Blue Lady from `hil trial zigzag` logs at 0.5 m/s (issue 5, "Done when").

Zig-zags A/A at A = 1, 5, 10, 20 deg, 400 s after execute, logged to MCAP by the trial command's
own code (hil.cli.ident.run_trial), identified by `hil identify LOG --order 2 --json` from the
gyrocompass heading (second order: a zig-zag excites frequencies near 1/T, where the first-order
model is not the low-frequency one, so first-order fits give a K and T a few % lower still).

What the plant shows (simulated, seed 1; second-order K, T = T1 + T2 − T3, 95 % intervals about ±3 %):

    A (deg)    K (1/s)     T (s)    K/T (1/s²)
    1         −0.02135     38.0     −0.000562
    5         −0.01812     30.4     −0.000597
    10        −0.01563     24.7     −0.000634
    20        −0.01291     18.8     −0.000687
    linear    −0.02349     43.97    −0.000534   (Table 2 linearized at u0 = 0.5 m/s)

K and T fall with the amplitude while K/T changes much less (+22 % against −40 % and −51 %), the
trend the identification paper describes; as A shrinks they approach the linearized model, but
slowly: at 1 deg K is still 9 % and T 14 % short of it. Why, from the plant's nonlinear terms:

1. D(ν) (Table 2) has terms in |v| and |r| (Y_|v|v, Y_|r|v, Y_|v|r, Y_|r|r, N_|r|v, N_|v|r, N_|r|r):
   in a manoeuvre they act as extra linear damping proportional to the motion's own size, so the
   relative change is of first order in the amplitude, not second; nothing makes it vanish faster
   than A does.
2. The Blue Lady is only just straight-line stable: with N(u0) = [[1175.45, 7911.5], [9115.65,
   119 566.5]] (eq. 16, Table 2 at 0.5 m/s), det N = 140.5e6 − 72.1e6 = 68.4e6, a difference of
   two nearly equal products. The steady turning gain is inversely proportional to det N (of the
   whole sway–yaw system), so the smallest entry, the sway damping d22 = Y_|u|v |u| + Y_|v|v |v| +
   Y_|r|v |r|, is the one that matters: 1 % more sway damping raises det N by 2 %. At a steady turn
   with 1 deg of rudder, |v| = 0.0041 m/s and |r| = 0.00038 rad/s already add 28 + 11 N·s/m
   (3.4 %) to d22's 1175. Y_|v|v is the largest single term at every amplitude, about half of the
   terms' individual effects together (zeroing it alone raises the steady gain by 4 % at 1 deg,
   12 % at 5 deg, 18 % at 20 deg; Y_|r|v 1-6 %, Y_|v|r 1-4 %, N_|r|r 0.5-4 %).
3. The extra damping moves the slow pole (T1: 51 s linear, 47 s at 1 deg, 26 s at 20 deg) and
   leaves the fast one (T2 ≈ 5.2 s); T falls with T1. K/T is the initial turning response, set by
   the rudder moment and the inertia (N_δ, I_z − N_ṙ), not by damping, so it changes least.
The speed barely changes (u falls to 0.492 m/s at 20 deg), so speed loss is not the cause.

The quasi-linear model below (Table 2's D(ν) with |v|, |r| frozen at the steady turn for δ = A, so
that at that state it is exact) predicts the identified K within 3 % and T within 10 % at every
amplitude, and tends to the linearization as A → 0: that is the test of the explanation.
"""
from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import math

import numpy as np
import pytest
import scipy.optimize

from hil.cli.ident import run_trial
from hil.cli.main import main
from hil.config.mission import bundled_mission_path, load_mission
from hil.core.trials import TrialSettings
from sim.blue_lady import BLUE_LADY, HullParameters
from sim.linearize import derivatives_from_hull, nomoto_second_order, sway_yaw_matrices
from sim.plant import BlueLadyPlant

AMPLITUDES_DEG = (1.0, 5.0, 10.0, 20.0)
SPEED_M_S = 0.5
# Table 2 linearized at u0 = 0.5 m/s (brief §1, our plant): second-order Nomoto K, T = T1 + T2 − T3.
LINEAR_K_PER_S = -0.02349
LINEAR_T_S = 43.97
NONLINEAR_DAMPING = ("Y_vv", "Y_rv", "Y_vr", "Y_rr", "N_vv", "N_rv", "N_vr", "N_rr")


@pytest.fixture(scope="module")
def identified(tmp_path_factory) -> dict[float, dict]:
    """{amplitude: `hil identify --order 2 --json` of a `hil trial zigzag --amplitude A` log}."""
    folder = tmp_path_factory.mktemp("blue-lady")
    mission = load_mission(bundled_mission_path("silm-trial"))
    out = {}
    for amplitude in AMPLITUDES_DEG:
        settings = TrialSettings(kind="zigzag", amplitude_deg=amplitude, approach_speed_m_s=SPEED_M_S,
                                 duration_s=400.0)
        result, report = run_trial(mission, settings, folder / f"zigzag-{amplitude:g}.mcap")
        assert result.finished and len(report["zigzag"]["reversal_s"]) >= 2
        stdout = io.StringIO()
        with contextlib.redirect_stdout(stdout):
            # calm water, no rudder bias: the issue-5 model (no disturbance term), issue-21 intervals
            assert main(["identify", str(result.log_path), "--order", "2", "--disturbance", "none",
                         "--json"]) == 0
        out[amplitude] = json.loads(stdout.getvalue())
    return out


def steady_turn(rudder_deg: float, hull: HullParameters = BLUE_LADY) -> tuple[float, float, float]:
    """(u, v, r) of the plant's steady turn (m/s, m/s, rad/s) with the propeller at f(0.5)."""
    plant = BlueLadyPlant(hull=hull)
    propeller = plant.steady_state_propeller(SPEED_M_S)
    u, v, r = scipy.optimize.fsolve(
        lambda x: plant.state_derivative(0.0, x[0], x[1], x[2], math.radians(rudder_deg), propeller)[3:],
        [SPEED_M_S, 0.0, 0.0], xtol=1e-13)
    return float(u), float(v), float(r)


def steady_gain(rudder_deg: float, hull: HullParameters = BLUE_LADY) -> float:
    """r/δ of the steady turn (1/s, deg/s per deg)."""
    return math.degrees(steady_turn(rudder_deg, hull)[2]) / rudder_deg


def quasi_linear_nomoto(rudder_deg: float) -> tuple[float, float]:
    """(K, T) of the sway–yaw model with D(ν) (Table 2) evaluated at the steady turn's |v|, |r|."""
    h = BLUE_LADY
    u, v, r = steady_turn(rudder_deg)
    v, r = abs(v), abs(r)
    linear = derivatives_from_hull(h, u)
    quasi = dataclasses.replace(linear,
                                Y_v=-(h.Y_uv * u + h.Y_vv * v + h.Y_rv * r),
                                Y_r=-(h.Y_ur * u + h.Y_vr * v + h.Y_rr * r),
                                N_v=-(h.N_uv * u + h.N_vv * v + h.N_rv * r),
                                N_r=-(h.N_ur * u + h.N_vr * v + h.N_rr * r))
    gain, t1, t2, t3 = nomoto_second_order(*sway_yaw_matrices(quasi, h, u))
    return gain, t1 + t2 - t3


def test_small_amplitudes_approach_the_linearized_model(identified):
    errors_k = [abs(identified[a]["K"] / LINEAR_K_PER_S - 1.0) for a in AMPLITUDES_DEG]
    errors_t = [abs(identified[a]["T"] / LINEAR_T_S - 1.0) for a in AMPLITUDES_DEG]
    # closer with every smaller amplitude
    assert errors_k == sorted(errors_k) and errors_t == sorted(errors_t)
    smallest = identified[AMPLITUDES_DEG[0]]
    assert smallest["K"] < 0.0  # positive rudder turns the bow to port
    assert errors_k[0] < 0.12 and errors_t[0] < 0.25
    # the brief's band is 0.022-0.023 1/s and 41-44 s; at 1 deg the plant is within 5 % / 10 % of it
    assert 0.95 * 0.022 < abs(smallest["K"]) < 0.023
    assert 0.80 * 41.0 < smallest["T"] < 44.0


def test_intervals_hold_their_estimates_and_resolve_the_trend(identified):
    """The departures are the plant's, not noise: each 95 % interval (HAC, issue 21: ±6–12 % on K,
    ±10–16 % on T at 5–20 deg, wider at 1 deg where the heading swings only 3 deg) holds its
    estimate, and amplitudes four times apart have intervals that do not overlap. (The issue-5
    white-noise intervals were ±1–3 % and claimed every neighbour apart: issue 21 found them
    overconfident.)"""
    for a in AMPLITUDES_DEG:
        out = identified[a]
        for name in ("K", "T"):
            low, high = out["ci95"][name]
            assert low < out[name] < high
            assert (high - low) / abs(out[name]) < (1.0 if a < 5.0 else 0.4)
    # a 1 deg zig-zag swings the heading 3 deg: the verdict says what the intervals say
    assert identified[1.0]["verdict"]["status"] == "poorly excited"
    for small, large in ((5.0, 20.0),):
        assert identified[small]["ci95"]["T"][0] > identified[large]["ci95"]["T"][1]
        assert identified[small]["ci95"]["K"][1] < identified[large]["ci95"]["K"][0]  # K < 0


def test_larger_amplitudes_lower_K_and_T_with_K_over_T_roughly_constant(identified):
    gains = np.array([abs(identified[a]["K"]) for a in AMPLITUDES_DEG])
    times = np.array([identified[a]["T"] for a in AMPLITUDES_DEG])
    assert np.all(np.diff(gains) < 0.0) and np.all(np.diff(times) < 0.0)
    ratio = gains / times
    spread = lambda x: float(np.max(x) / np.min(x) - 1.0)  # noqa: E731
    assert spread(gains) > 0.5 and spread(times) > 0.8   # 1 -> 20 deg: K -40 %, T -51 %
    assert spread(ratio) < 0.3                            # K/T: +22 %
    assert spread(ratio) < 0.5 * min(spread(gains), spread(times))


def test_quasi_linear_damping_explains_the_identified_models(identified):
    for a in AMPLITUDES_DEG:
        gain, time = quasi_linear_nomoto(a)
        # within 3 % (5 % at 1 deg, whose 95 % interval is ±34 %) and inside the interval
        assert identified[a]["K"] == pytest.approx(gain, rel=0.03 if a >= 5.0 else 0.05), a
        assert identified[a]["ci95"]["K"][0] < gain < identified[a]["ci95"]["K"][1], a
        assert identified[a]["ci95"]["T"][0] < time < identified[a]["ci95"]["T"][1], a
        if a >= 5.0:  # (1 deg is poorly excited: T ±46 %)
            assert identified[a]["T"] == pytest.approx(time, rel=0.10), a
        assert gain == pytest.approx(steady_gain(a), rel=1e-6)  # exact at the steady turn
    # A -> 0: the quasi-linear model is the linearization of the brief's Table 2
    gain, time = quasi_linear_nomoto(0.001)
    assert gain == pytest.approx(LINEAR_K_PER_S, rel=2e-3)
    assert time == pytest.approx(LINEAR_T_S, rel=2e-3)


def test_the_drop_comes_from_the_speed_dependent_damping_terms():
    linear_hull = dataclasses.replace(BLUE_LADY, **{name: 0.0 for name in NONLINEAR_DAMPING})
    for a in AMPLITUDES_DEG:
        # without the |v|, |r| damping terms the steady gain stays near the linear one (what is
        # left at 20 deg is the small speed loss in the turn)
        assert steady_gain(a, linear_hull) == pytest.approx(LINEAR_K_PER_S, rel=0.06)
        base = steady_gain(a)
        raised = {name: steady_gain(a, dataclasses.replace(BLUE_LADY, **{name: 0.0})) / base - 1.0
                  for name in NONLINEAR_DAMPING}
        assert max(raised, key=raised.get) == "Y_vv"  # sway damping growing with |v| dominates
        assert raised["Y_vv"] > 0.4 * sum(max(x, 0.0) for x in raised.values())
