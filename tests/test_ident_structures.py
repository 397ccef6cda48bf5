"""The model equations both identification and validation simulate through (hil.ident.structures)."""
import numpy as np
import pytest

from hil.ident import structures
from sim.nomoto import NomotoFirstOrder, NomotoSecondOrder, simulate, zigzag

BLUE_LADY_1 = NomotoFirstOrder(-0.0234, 44.1)
BLUE_LADY_2 = NomotoSecondOrder(-0.02193, 5.20, 48.47, 12.41)


def test_nomoto1_matches_the_exact_linear_simulation():
    record = zigzag(BLUE_LADY_1, amplitude_deg=10.0, duration_s=400.0, dt_s=0.5)
    psi, r = structures.simulate("nomoto1", {"K": -0.0234, "T": 44.1, "delta0_deg": 0.0},
                                 record.t_s, record.delta_deg, 0.0, 0.0)
    # (the zig-zag's rudder turns its corners between the 0.5 s samples: 1e-3 of the range)
    assert np.max(np.abs(psi - record.psi_deg)) < 1e-3 * np.ptp(record.psi_deg)
    assert np.max(np.abs(r - record.r_deg_s)) < 1e-3 * np.ptp(record.r_deg_s)


def test_nomoto2_matches_the_exact_linear_simulation():
    t = np.arange(0.0, 300.0, 0.2)
    delta = 10.0 * np.sign(np.sin(2 * np.pi * t / 120.0))
    delta = np.convolve(delta, np.ones(15) / 15, mode="same")  # a rate-limited rudder, roughly
    exact = simulate(BLUE_LADY_2, t, delta)
    params = {"K": -0.02193, "T1": 5.20, "T2": 48.47, "T3": 12.41, "delta0_deg": 0.0}
    # from rest in the plant's state (z = z' = 0): r(0) = 0, r'(0) = K T3 δ(0) / (T1 T2)
    r_dot0 = -0.02193 * 12.41 * delta[0] / (5.20 * 48.47)
    psi, r = structures.simulate("nomoto2", params, t, delta, 0.0, 0.0, r_dot0)
    assert np.max(np.abs(psi - exact.psi_deg)) < 1e-3 * np.ptp(exact.psi_deg)
    assert np.max(np.abs(r - exact.r_deg_s)) < 1e-3 * np.ptp(exact.r_deg_s)


def test_norrbin_reduces_to_nomoto1_and_its_cubic_slows_the_turn():
    t = np.arange(0.0, 200.0, 0.1)
    delta = np.full_like(t, 10.0)
    base = {"K": -0.0234, "T": 44.1, "delta0_deg": 1.0}
    psi1, r1 = structures.simulate("nomoto1", base, t, delta, 5.0, 0.0)
    psi0, r0 = structures.simulate("norrbin", {**base, "n3": 0.0}, t, delta, 5.0, 0.0)
    np.testing.assert_allclose(psi0, psi1)
    _, r3 = structures.simulate("norrbin", {**base, "n3": 20.0}, t, delta, 5.0, 0.0)
    assert abs(r3[-1]) < abs(r1[-1])
    steady = structures.steady_rate_deg_s("norrbin", {**base, "n3": 20.0}, 10.0)
    assert steady + 20.0 * steady ** 3 == pytest.approx(-0.0234 * 9.0)


def test_time_varying_disturbance_is_a_function_of_t():
    t = np.arange(0.0, 100.0, 0.5)
    params = {"K": -0.02, "T": 20.0, "delta0_deg": lambda t_s: 0.05 * t_s}
    psi, r = structures.simulate("nomoto1", params, t, 0.05 * t, 0.0, 0.0)
    assert np.max(np.abs(psi)) < 1e-9  # δ − δ0(t) ≡ 0: the boat goes straight


@pytest.mark.parametrize("model", structures.MODELS)
def test_nondimensional_round_trip_and_scaling(model):
    names = structures.parameter_names(model)
    params = dict(zip(names, [-0.02, 30.0, 5.0, 12.0, 0.5][:len(names) - 1] + [0.7]))
    nd = structures.to_nondimensional(model, params, 0.8, 13.78)
    assert nd["K_prime"] == pytest.approx(-0.02 * 13.78 / 0.8)
    back = structures.from_nondimensional(model, nd, 0.8, 13.78)
    assert back == pytest.approx(params)
    # the same non-dimensional model is slower at a lower speed
    slow = structures.from_nondimensional(model, nd, 0.4, 13.78)
    assert slow[names[1]] == pytest.approx(2.0 * params[names[1]])


def test_norrbin_nondimensional_equation_is_the_same_equation():
    """T' dr'/dt' + r' + n3' r'³ = K' δ in t' = t U/L: simulate both and compare r' = r L/U."""
    speed, length = 0.8, 13.78
    params = {"K": -0.03, "T": 25.0, "n3": 15.0, "delta0_deg": 0.0}
    nd = structures.to_nondimensional("norrbin", params, speed, length)
    t = np.arange(0.0, 150.0, 0.1)
    delta = 10.0 * np.sign(np.sin(t / 15.0))
    _, r = structures.simulate("norrbin", params, t, delta, 0.0, 0.0)
    nd_params = {"K": nd["K_prime"], "T": nd["T_prime"], "n3": nd["n3_prime"], "delta0_deg": 0.0}
    _, r_nd = structures.simulate("norrbin", nd_params, t * speed / length, delta, 0.0, 0.0)
    np.testing.assert_allclose(r_nd, r * length / speed, rtol=1e-4, atol=1e-6)


def test_unknown_model_is_refused():
    with pytest.raises(ValueError, match="nomoto3"):
        structures.parameter_names("nomoto3")


def test_heading_dependent_disturbance_acts_as_a_spring():
    """δ0 + g (ψ − ψ_ref) with K g > 0 (K < 0, g < 0 here) is a weathervane that pulls ψ back:
    an overdamped spring, slow pole K g / ... ≈ 1/500 s."""
    t = np.arange(0.0, 600.0, 0.1)
    params = {"K": -0.02, "T": 15.0, "delta0_deg": 0.0, "psi_gain": -0.1, "psi_ref_deg": 0.0}
    psi, r = structures.simulate("nomoto1", params, t, np.zeros_like(t), 10.0, 0.0)
    assert 0.0 < psi[-1] < 5.0 and np.all(np.diff(psi[10:]) < 0.0)
    free, _ = structures.simulate("nomoto1", {**params, "psi_gain": 0.0}, t, np.zeros_like(t), 10.0, 0.0)
    np.testing.assert_allclose(free, 10.0)
