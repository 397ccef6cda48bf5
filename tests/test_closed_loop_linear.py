"""The track controllers on the linearized sway–yaw model: stable where the brief says, unstable otherwise.

Plant (Tomera 2016, eq. 17–19 and 25, 28), SI with angles in rad, y + to starboard (hil/base/frames.py):

    [v̇, ṙ] = A1 [v, r] + B1 δ_rad,   ψ̇ = r,   ẏ = u0 ψ + v,   ẏ_I = y

Controller: δ_deg = K · x_deg over hil.core.controllers.STATE_NAMES, with x_deg = D x_SI, D = diag(1, 180/π,
180/π, 1, 1), so δ_rad = (π/180) K D x_SI and the closed loop is A + B (π/180) K D. K comes from the gain
dataclasses (one source of the numbers) and test_controllers checks that update() computes K · x.
A1, B1 come from sim.linearize (Table 3 at 0.5 m/s; Table 2 re-linearized with the actuator model's
control derivatives at other speeds).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from hil.core.controllers import LqgGains, PdpiGains
from sim.blue_lady import BLUE_LADY
from sim.linearize import TABLE3, derivatives_from_hull, sway_yaw_matrices

DEG_STATE = np.diag([1.0, 180.0 / math.pi, 180.0 / math.pi, 1.0, 1.0])

# brief, "Units and signs": closed-loop eigenvalues at 0.5 m/s with Table 3
LQG_EIGENVALUES_0P5 = [-0.201, -0.0033 + 0.0157j, -0.0033 - 0.0157j, -0.016, -0.0091]
PDPI_EIGENVALUES_0P5 = [-0.262, -0.040, -0.0018 + 0.0098j, -0.0018 - 0.0098j, -0.0073]


def closed_loop(a1: np.ndarray, b1: np.ndarray, u0_m_s: float, feedback_deg: np.ndarray,
                state_scale: np.ndarray = DEG_STATE, output_scale: float = math.pi / 180.0) -> np.ndarray:
    """A_cl of [v, r, ψ, y, y_I] (SI) with δ_rad = output_scale · K · state_scale · x."""
    a = np.zeros((5, 5))
    a[0:2, 0:2] = a1
    a[2, 1] = 1.0            # ψ̇ = r
    a[3, 0] = 1.0            # ẏ = v + u0 ψ  (eq. 25, y + to starboard)
    a[3, 2] = u0_m_s
    a[4, 3] = 1.0            # ẏ_I = y      (eq. 28)
    b = np.concatenate([np.ravel(b1), np.zeros(3)])
    return a + output_scale * np.outer(b, np.asarray(feedback_deg) @ state_scale)


def eigenvalues(derivs, u0_m_s: float, feedback_deg: np.ndarray, **kwargs) -> np.ndarray:
    a1, b1 = sway_yaw_matrices(derivs, BLUE_LADY, u0_m_s)
    return np.linalg.eigvals(closed_loop(a1, b1, u0_m_s, feedback_deg, **kwargs))


def assert_same_spectrum(found: np.ndarray, expected: list[complex], tol: float) -> None:
    remaining = list(expected)
    for value in found:
        nearest = min(remaining, key=lambda e: abs(e - value))
        assert abs(nearest - value) < tol, (found, expected)
        remaining.remove(nearest)


CONTROLLERS = {"lqg": LqgGains().feedback_vector(), "pdpi": PdpiGains().feedback_vector()}


def test_plant_rudder_sign_is_the_frames_convention() -> None:
    # positive δ turns the bow to port: ṙ < 0 (B1[1] < 0); the rudder force itself pushes the hull
    # to starboard (B1[0] > 0), as an aft rudder turning the bow to port does
    _, b1 = sway_yaw_matrices(TABLE3, BLUE_LADY, 0.5)
    assert b1[1] < 0.0 and b1[0] > 0.0
    np.testing.assert_allclose(b1, [0.0074868, -0.0010798], rtol=1e-4)  # brief's worked B1


def test_lqg_eigenvalues_match_the_brief_at_0p5() -> None:
    assert_same_spectrum(eigenvalues(TABLE3, 0.5, CONTROLLERS["lqg"]), LQG_EIGENVALUES_0P5, 1e-3)


def test_pdpi_eigenvalues_match_the_brief_at_0p5() -> None:
    assert_same_spectrum(eigenvalues(TABLE3, 0.5, CONTROLLERS["pdpi"]), PDPI_EIGENVALUES_0P5, 1e-3)


@pytest.mark.parametrize("controller", sorted(CONTROLLERS))
@pytest.mark.parametrize("u0_m_s", [0.5, 0.8])
def test_stable_with_the_hull_linearized_at_each_speed(controller: str, u0_m_s: float) -> None:
    found = eigenvalues(derivatives_from_hull(BLUE_LADY, u0_m_s), u0_m_s, CONTROLLERS[controller])
    assert np.max(found.real) < -1e-3


def test_table3_is_a_0p5_model_frozen_at_0p8_lqg_goes_unstable() -> None:
    # finding: the brief's "stable at 0.8 m/s" needs derivatives re-linearized at 0.8 (test above).
    # Table 3's 0.5 m/s derivatives with only u0 changed in N(u0) leave the LQG loop with a slowly
    # growing oscillation (Re ≈ +0.005 1/s), while PDPI stays stable.
    assert np.max(eigenvalues(TABLE3, 0.8, CONTROLLERS["lqg"]).real) > 1e-3
    assert np.max(eigenvalues(TABLE3, 0.8, CONTROLLERS["pdpi"]).real) < -1e-3


# -- the other readings are unstable (brief: "any other reading ... was unstable") ---------------------

READINGS = {
    # δ = −K · x in our signs (the paper's printed minus of eq. 31 taken with B = [−Y_δ, −N_δ])
    "rudder sign flipped": dict(feedback_sign=np.array([-1.0, -1.0, -1.0, -1.0, -1.0])),
    # gains read as SI: δ_rad = K · x_SI (r rad/s, ψ rad)
    "gains in radians": dict(state_scale=np.eye(5), output_scale=1.0),
    # PDPI's eq. 32 literally in our signs: δ = K_P (ψ_k − ψ) + K_D (−r) + k4 y + k5 y_I
    "heading terms flipped": dict(feedback_sign=np.array([1.0, -1.0, -1.0, 1.0, 1.0])),
    # cross-track positive to port (eq. 27 as printed) with everything else as ours
    "cross-track to port": dict(feedback_sign=np.array([1.0, 1.0, 1.0, -1.0, -1.0])),
}


@pytest.mark.parametrize("reading", sorted(READINGS))
@pytest.mark.parametrize("controller", sorted(CONTROLLERS))
@pytest.mark.parametrize("u0_m_s", [0.5, 0.8])
def test_other_readings_are_unstable(reading: str, controller: str, u0_m_s: float) -> None:
    options = dict(READINGS[reading])
    feedback = CONTROLLERS[controller] * options.pop("feedback_sign", np.ones(5))
    derivs = TABLE3 if u0_m_s == 0.5 else derivatives_from_hull(BLUE_LADY, u0_m_s)
    found = eigenvalues(derivs, u0_m_s, feedback, **options)
    assert np.max(found.real) > 1e-3, (reading, controller, found)
