"""Nomoto identification: from ψ, bias, stacked windows, refusals, intervals, fit, JSON."""
import json
import math

import numpy as np
import pytest

from hil.ident.modulating import IdentificationError
from hil.ident.nomoto import (
    Segment,
    fit_percent,
    identify,
    identify_record,
    model_response,
    physical_parameters,
)
from sim.nomoto import (
    NomotoFirstOrder,
    NomotoSecondOrder,
    exponential_response,
    exponential_rudder_deg,
    ramp_step_response,
    ramp_step_rudder_deg,
    simulate,
    zigzag,
)

# Mariner-class vessel, Wysocki eq. (20) and (26).
MARINER_1 = NomotoFirstOrder(0.1830, 105.64)
MARINER_2 = NomotoSecondOrder(0.1830, 7.91, 116.28, 18.55)
T_S = np.linspace(0.0, 20.0, 20001)


@pytest.fixture(scope="module")
def zigzag_1():
    return zigzag(MARINER_1, amplitude_deg=10.0, duration_s=600.0, dt_s=0.5)


def test_first_order_from_heading_exact():
    """T ψ'' + ψ' = K δ: one integration order more, no derivative of ψ taken."""
    r, psi = ramp_step_response(MARINER_1, T_S)
    functions = ["(t*(t-20)*exp(-t))**2", "(t*sin(t-20))**2"]  # Table 1 row 1, squared (degree 2)
    result = identify([Segment(T_S, ramp_step_rudder_deg(T_S), psi)], output="psi", functions=functions)
    assert result.K == pytest.approx(0.1830, rel=1e-5)
    assert result.T == pytest.approx(105.64, rel=1e-5)
    assert result.output == "psi"


def test_second_order_from_heading_exact():
    r, psi = exponential_response(MARINER_2, T_S)
    # degree 3 needed: cubes of degree-1 functions of Table 2
    functions = ["(t*(t-20))**3*exp(-t)", "(t*sin(t-20))**3", "((t-20)*sin(t))**3",
                 "(sin(t)*sin(t-20))**3", "(cos(0.1*pi*t)-1)**3"]
    result = identify([Segment(T_S, exponential_rudder_deg(T_S), psi + 37.0)], order=2, output="psi",
                      functions=functions)
    for got, true in zip((result.K, result.T1, result.T2, result.T3), (0.1830, 7.91, 116.28, 18.55)):
        assert got == pytest.approx(true, rel=1e-5)


def test_heading_offset_does_not_matter(zigzag_1):
    base = identify([Segment(zigzag_1.t_s, zigzag_1.delta_deg, zigzag_1.psi_deg)], output="psi")
    shifted = identify([Segment(zigzag_1.t_s, zigzag_1.delta_deg, zigzag_1.psi_deg + 270.0)],
                       output="psi")
    assert shifted.K == pytest.approx(base.K, rel=1e-9)
    # 1e-3: a 2 Hz record of a rate-limited rudder misses the kinks between samples
    assert base.K == pytest.approx(0.1830, rel=1e-3) and base.T == pytest.approx(105.64, rel=1e-3)


@pytest.mark.parametrize("order,output", [(1, "r"), (1, "psi"), (2, "r"), (2, "psi")])
def test_rudder_bias_is_estimated(order, output):
    plant = MARINER_1 if order == 1 else MARINER_2
    z = zigzag(plant, amplitude_deg=10.0, duration_s=600.0, dt_s=0.2)
    bias_deg = 1.5  # the plant turns as if the rudder were δ − 1.5°
    response = simulate(plant, z.t_s, z.delta_deg - bias_deg)
    y = response.r_deg_s if output == "r" else response.psi_deg
    result = identify([Segment(z.t_s, z.delta_deg, y)], order=order, output=output, bias=True)
    assert result.bias_deg == pytest.approx(bias_deg, abs=1e-3)
    assert result.K == pytest.approx(plant.K_per_s, rel=1e-3)
    assert result.T == pytest.approx(plant.T_s, rel=1e-3)
    assert "bias_deg" in result.to_json_dict()
    try:
        unbiased = identify([Segment(z.t_s, z.delta_deg, y)], order=order, output=output)
    except IdentificationError as refused:
        # without the bias term the second-order fit has no positive time constants: refused
        assert order == 2 and "not a positive time constant" in str(refused)
        return
    assert abs(unbiased.K / plant.K_per_s - 1) > 10 * abs(result.K / plant.K_per_s - 1)
    assert "bias_deg" not in unbiased.to_json_dict()


def test_second_order_time_constants_from_zigzag():
    z = zigzag(MARINER_2, amplitude_deg=10.0, duration_s=900.0, dt_s=0.2)
    result = identify([Segment(z.t_s, z.delta_deg, z.r_deg_s)], order=2)
    for got, true in zip((result.K, result.T1, result.T2, result.T3), (0.1830, 7.91, 116.28, 18.55)):
        assert got == pytest.approx(true, rel=2e-3)
    assert result.T == pytest.approx(7.91 + 116.28 - 18.55, rel=2e-3)


def test_windows_and_trials_stack_into_one_estimate():
    small = zigzag(MARINER_1, amplitude_deg=5.0, duration_s=400.0, dt_s=0.5)
    large = zigzag(MARINER_1, amplitude_deg=20.0, switch_heading_deg=10.0, duration_s=500.0, dt_s=0.25)
    rng = np.random.default_rng(7)
    segs = [Segment(z.t_s, z.delta_deg, z.r_deg_s + 0.01 * rng.standard_normal(z.t_s.size))
            for z in (small, large)]
    both = identify(segs)
    assert both.K == pytest.approx(0.1830, rel=5e-3)
    assert both.windows == [[0.0, 400.0], [0.0, 500.0]]
    # two noise realizations of one trial: the stacked standard error shrinks by about √2
    again = Segment(large.t_s, large.delta_deg, large.r_deg_s + 0.01 * rng.standard_normal(large.t_s.size))
    single, twice = identify([segs[1]]), identify([segs[1], again])
    assert twice.std_error["K"] == pytest.approx(single.std_error["K"] / math.sqrt(2), rel=0.25)
    # windows of one record
    rec = identify_record(large.t_s, large.delta_deg, large.r_deg_s, windows_s=[(0, 200), (250, 500)])
    assert rec.windows == [[0.0, 200.0], [250.0, 500.0]] and rec.window == [0.0, 500.0]
    assert rec.K == pytest.approx(0.1830, rel=1e-4)


def test_confidence_intervals_cover_about_95_percent(zigzag_1):
    """40 seeded noisy runs (r noise 5 % of rms, rudder 0.1°): the 95 % intervals hold the truth
    in roughly 95 % of them (binomial: 34 … 40 of 40 is the plausible range)."""
    z = zigzag_1
    rms = float(np.sqrt(np.mean(z.r_deg_s ** 2)))
    hits = {"K": 0, "T": 0}
    for seed in range(40):
        rng = np.random.default_rng(seed)
        r = z.r_deg_s + 0.05 * rms * rng.standard_normal(z.t_s.size)
        d = z.delta_deg + 0.1 * rng.standard_normal(z.t_s.size)
        result = identify([Segment(z.t_s, d, r)])
        for name, true in (("K", 0.1830), ("T", 105.64)):
            lo, hi = result.ci95[name]
            hits[name] += lo <= true <= hi
    assert 34 <= hits["K"] <= 40 and 34 <= hits["T"] <= 40, hits


def test_fit_percent_measures_the_simulated_response(zigzag_1):
    z = zigzag_1
    exact = identify([Segment(z.t_s, z.delta_deg, z.r_deg_s)])
    assert exact.fit_percent > 99.99
    rng = np.random.default_rng(1)
    noisy = identify([Segment(z.t_s, z.delta_deg, z.r_deg_s + 0.1 * rng.standard_normal(z.t_s.size))])
    rms = float(np.std(z.r_deg_s))
    # NRMSE of white noise σ against a signal of spread rms: 100 (1 − σ/rms)
    assert noisy.fit_percent == pytest.approx(100 * (1 - 0.1 / rms), abs=1.0)
    z2 = zigzag(MARINER_2, amplitude_deg=10.0, duration_s=600.0, dt_s=0.5)
    mismatch = identify([Segment(z2.t_s, z2.delta_deg, z2.r_deg_s)], order=1)
    assert mismatch.fit_percent < 98.0  # a first-order model of a second-order ship


def test_model_response_is_the_model_on_the_measured_rudder(zigzag_1):
    """The identified model re-simulated on the record's rudder, its initial state fitted: on exact
    data the measurement itself; fit_percent is the NRMSE of exactly this response."""
    z = zigzag_1
    segment = Segment(z.t_s, z.delta_deg, z.psi_deg)
    result = identify([segment], output="psi")
    response = model_response(result, segment)
    assert response.shape == z.psi_deg.shape
    assert np.max(np.abs(response - z.psi_deg)) < 1e-3 * np.ptp(z.psi_deg)
    rng = np.random.default_rng(2)
    noisy = Segment(z.t_s, z.delta_deg, z.psi_deg + 0.5 * rng.standard_normal(z.t_s.size))
    fitted = model_response(result, noisy)
    spread = np.linalg.norm(noisy.output - np.mean(noisy.output))
    assert fit_percent(result, [noisy]) == pytest.approx(
        100 * (1 - np.linalg.norm(noisy.output - fitted) / spread), rel=1e-12)


def test_json_dict_has_the_cli_fields(zigzag_1):
    z = zigzag_1
    first = identify([Segment(z.t_s, z.delta_deg, z.r_deg_s)]).to_json_dict()
    assert set(first) == {"model", "output", "K", "T", "alpha", "J_f", "condition", "ci95",
                          "fit_percent", "window"}
    assert first["model"] == "nomoto1" and len(first["alpha"]) == 2
    z2 = zigzag(MARINER_2, amplitude_deg=10.0, duration_s=600.0, dt_s=0.5)
    second = identify([Segment(z2.t_s, z2.delta_deg, z2.r_deg_s)], order=2, bias=True).to_json_dict()
    assert {"T1", "T2", "T3", "bias_deg"} <= set(second) and len(second["alpha"]) == 5
    assert set(second["ci95"]) == {"K", "T", "T1", "T2", "T3", "bias_deg"}
    json.dumps(second, allow_nan=False)


def test_square_system_has_no_interval():
    """k = m + n + 1: J_f is zero by construction, no degrees of freedom are left for a variance."""
    r, _ = ramp_step_response(MARINER_1, T_S)
    result = identify([Segment(T_S, ramp_step_rudder_deg(T_S), r)],
                      functions=["t*(t-20)*exp(-t)", "t*sin(t-20)"])
    assert result.ci95["K"] is None and result.to_json_dict()["ci95"]["T"] is None


# --- refusals -------------------------------------------------------------------------------

def test_constant_input_is_refused():
    t = np.linspace(0, 300, 1501)
    with pytest.raises(IdentificationError, match="input is constant"):
        identify([Segment(t, np.full_like(t, 5.0), 0.9 * (1 - np.exp(-t / 100)))])


def test_too_short_window_is_refused(zigzag_1):
    z = zigzag_1
    with pytest.raises(IdentificationError, match="samples"):
        identify_record(z.t_s, z.delta_deg, z.r_deg_s, windows_s=[(100.0, 102.0)])
    switch_s = float(z.t_s[np.flatnonzero(np.diff(z.delta_deg) < 0)[0]])  # the rudder is moving here
    with pytest.raises(IdentificationError, match="too short|sample intervals"):
        identify_record(z.t_s, z.delta_deg, z.r_deg_s, windows_s=[(switch_s - 1.0, switch_s + 4.0)])
    with pytest.raises(IdentificationError, match="outside the record"):
        identify_record(z.t_s, z.delta_deg, z.r_deg_s, windows_s=[(500.0, 700.0)])


def test_nan_and_gaps_are_refused(zigzag_1):
    z = zigzag_1
    r = z.r_deg_s.copy()
    r[300] = math.nan
    with pytest.raises(IdentificationError, match=r"NaN.*t = 150"):
        identify([Segment(z.t_s, z.delta_deg, r)])
    keep = (z.t_s < 200) | (z.t_s > 260)
    with pytest.raises(IdentificationError, match="gap of 61 s"):
        identify([Segment(z.t_s[keep], z.delta_deg[keep], z.r_deg_s[keep])])


def test_bad_function_is_refused(zigzag_1):
    z = zigzag_1
    with pytest.raises(IdentificationError, match="fails eq. \\(2\\)"):
        identify([Segment(z.t_s, z.delta_deg, z.r_deg_s)], functions=["t*(t-600)", "t*sin(t)"])
    with pytest.raises(IdentificationError, match="not allowed"):
        identify([Segment(z.t_s, z.delta_deg, z.r_deg_s)], functions=["__import__('os')"])


def test_too_few_functions_are_refused(zigzag_1):
    z = zigzag_1
    with pytest.raises(IdentificationError, match="k >= m \\+ n \\+ 1 = 4"):
        identify([Segment(z.t_s, z.delta_deg, z.r_deg_s)], order=2,
                 functions=["(t*(t-600))**2", "(t*sin(t-600))**2"])


def test_non_identifiable_structure_is_refused():
    """A first-order response asked for a second-order model: the extra terms are not determined."""
    r, _ = ramp_step_response(MARINER_1, T_S)
    with pytest.raises(IdentificationError, match="ill-conditioned|complex"):
        identify([Segment(T_S, ramp_step_rudder_deg(T_S), r)], order=2, family="loeb-cahen", count=6)


def test_complex_time_constants_are_refused():
    # a1/a0 = 10 s, a2/a0 = 50 s²: s² − 10 s + 50 has complex roots
    with pytest.raises(IdentificationError, match="complex time constants"):
        physical_parameters(np.array([5.0, 50.0, 250.0, 3.0]), order=2, bias=False)
