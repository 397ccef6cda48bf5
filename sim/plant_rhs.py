"""The plant's right-hand side as a closure over its constants, for the RK4's inner loop.

``BlueLadyPlant.state_derivative`` reads each hull, mass-matrix and propulsion coefficient as an
attribute on every one of its four evaluations a step, and calls ``relative_accelerations``; that
lookup and call were about half of the plant's instructions. ``constant_derivative`` binds the
coefficients once (closure cells) and writes ``relative_accelerations`` out in place: the same
operations on the same floats in the same order, so the results are bit for bit those of
``state_derivative`` (tests/test_plant.py compares them). It covers the plant without wind or
random weather (a constant current is allowed); with either, the plant keeps ``state_derivative``.
"""
from __future__ import annotations

import math
from collections.abc import Callable

from sim.actuators import PropulsionModel
from sim.blue_lady import HullParameters, HullTerms

Derivative = Callable[[float, float, float, float, float, float],
                      tuple[float, float, float, float, float, float]]
"""(ψ rad, u m/s, v m/s, r rad/s, rudder rad, propeller) -> (ẋ, ẏ, ψ̇, u̇, v̇, ṙ)."""


def constant_derivative(hull: HullParameters, terms: HullTerms, model: PropulsionModel,
                        current_north_m_s: float, current_east_m_s: float) -> Derivative:
    """state_derivative for a hull in a constant current (m/s, NED) with no wind, no waves."""
    cos, sin = math.cos, math.sin
    cn, ce = current_north_m_s, current_east_m_s
    zero_thrust, thrust_nn, thrust_nu = model.zero_thrust_propeller, model.thrust_nn, model.thrust_nu
    # the force coefficients negated once: -y_delta * lift is (-y_delta) * lift, the same product
    design_speed, minus_y_delta, minus_n_delta = (model.design_speed_m_s, -model.rudder_y_delta,
                                                  -model.rudder_n_delta)
    m, x_g, y_vdot, y_rdot, x_uu = hull.m, hull.x_G, hull.Y_vdot, hull.Y_rdot, hull.X_uu
    y_uv, y_vv, y_rv, y_ur, y_vr, y_rr = hull.Y_uv, hull.Y_vv, hull.Y_rv, hull.Y_ur, hull.Y_vr, hull.Y_rr
    n_uv, n_vv, n_rv, n_ur, n_vr, n_rr = hull.N_uv, hull.N_vv, hull.N_rv, hull.N_ur, hull.N_vr, hull.N_rr
    m11, inv22, inv23, inv32, inv33 = terms.m11, terms.inv22, terms.inv23, terms.inv32, terms.inv33

    def derivative(psi: float, u: float, v: float, r: float, rudder: float, propeller: float
                   ) -> tuple[float, float, float, float, float, float]:
        c, s = cos(psi), sin(psi)
        u_c = c * cn + s * ce
        v_c = c * ce - s * cn  # = -s * cn + c * ce: IEEE addition commutes, a - b is a + (-b)
        u_r = u - u_c
        shifted = propeller - zero_thrust
        abs_shifted = abs(shifted)
        thrust = thrust_nn * shifted * abs_shifted - thrust_nu * abs_shifted * u_r
        ratio = u_r / design_speed
        lift = rudder * ratio * abs(ratio)
        tau_y, tau_n = minus_y_delta * lift, minus_n_delta * lift
        # relative_accelerations(terms, hull, u_r, v - v_c, r, thrust, tau_y, tau_n) written out
        v_r = v - v_c
        au, av, ar = abs(u_r), abs(v_r), abs(r)
        c31 = m * (x_g * r + v_r) - y_vdot * v_r - y_rdot * r
        c23 = m11 * u_r
        d22 = y_uv * au + y_vv * av + y_rv * ar
        d23 = y_ur * au + y_vr * av + y_rr * ar
        d32 = n_uv * au + n_vv * av + n_rv * ar
        d33 = n_ur * au + n_vr * av + n_rr * ar
        rhs_y = tau_y - c23 * r - d22 * v_r - d23 * r
        rhs_n = tau_n - c31 * u_r + c23 * v_r - d32 * v_r - d33 * r
        du = (thrust + c31 * r - x_uu * au * u_r) / m11
        dv = inv22 * rhs_y + inv23 * rhs_n
        dr = inv32 * rhs_y + inv33 * rhs_n
        return c * u - s * v, s * u + c * v, r, du + r * v_c, dv - r * u_c, dr

    return derivative

