"""Blue Lady: 3-DOF nonlinear manoeuvring model of the 1:24 tanker model (Tomera 2016, eq. 7–10).

Usage::

    eta_dot, nu_dot = dynamics(eta, nu, tau, BLUE_LADY, nu_current)

Equations of motion (Tomera 2016 eq. 7–10; Fossen, *Handbook of Marine Craft Hydrodynamics and
Motion Control*, 2nd ed. 2021, §6–8)::

    η̇ = R(ψ) ν                                   η = [x_north m, y_east m, ψ rad]
    M ν̇_r + C(ν_r) ν_r + D(ν_r) ν_r = τ          ν = [u m/s, v m/s, r rad/s]

    M = [[m − X_u̇, 0, 0], [0, m − Y_v̇, m x_G − Y_ṙ], [0, m x_G − N_v̇, I_z − N_ṙ]]
    C(ν) = [[0, 0, −c31], [0, 0, (m − X_u̇) u], [c31, −(m − X_u̇) u, 0]],
           c31 = m (x_G r + v) − Y_v̇ v − Y_ṙ r
    D(ν) = [[d11, 0, 0], [0, d22, d23], [0, d32, d33]]
           d11 = X_|u|u |u|
           d22 = Y_|u|v |u| + Y_|v|v |v| + Y_|r|v |r|,   d23 = Y_|u|r |u| + Y_|v|r |v| + Y_|r|r |r|
           d32 = N_|u|v |u| + N_|v|v |v| + N_|r|v |r|,   d33 = N_|u|r |u| + N_|v|r |v| + N_|r|r |r|

Sign of D: eq. 10 prints −d11 …, which with Table 2's signs makes surge damping negative (the boat
would accelerate by itself); D is used here with the entries as listed, which reproduces Table 3 at
u0 = 0.5 m/s (d11 = 96.95 ≈ −X_u = 97.2, d22 = 1175 ≈ −Y_v = 1193, d33 = 27 807 ≈ −N_r = 27 911).

Current: a constant, irrotational current of body-frame velocity ν_c = R(ψ)ᵀ [V_N, V_E, 0] enters
through the relative velocity ν_r = ν − ν_c (Fossen 2021, §10.3). The rigid-body part satisfies
M_RB ν̇ + C_RB(ν) ν = M_RB ν̇_r + C_RB(ν_r) ν_r for such a current (Fossen's property of irrotational
constant currents, ibid.), so the whole left side may be written in ν_r, and ν̇ = ν̇_r + ν̇_c with
ν̇_c = [r v_c, −r u_c, 0] (the NED current is constant; only its body components turn). Kinematics
use the absolute ν.

Units: SI, angles in radians, yaw rate in rad/s, forces N, moment N·m. τ = [X N, Y N, N N·m] with Y
positive to starboard and N positive turning the bow to starboard.

References: Tomera M., *Track-keeping of a physical model of the tanker along a specified route*
(2016), eq. 7–10, Table 2; Fossen's PythonVehicleSimulator ``shipClarke83.py`` for the layout.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from hil.base.frames import rotation_body_to_ned


@dataclass(frozen=True, slots=True)
class HullParameters:
    """Rigid-body, added-mass and quadratic damping parameters (Tomera 2016, Table 2, SI).

    m kg, I_z kg·m², x_G m (CG forward of the body origin), added masses X_udot kg, Y_vdot kg,
    Y_rdot kg·m, N_vdot kg·m, N_rdot kg·m². Damping coefficients in the paper's D(ν) entries:
    X_uu = X_|u|u kg/m, Y_uv = Y_|u|v, Y_vv = Y_|v|v kg/m; Y_rv = Y_|r|v, Y_ur = Y_|u|r kg;
    Y_vr = Y_|v|r kg, Y_rr = Y_|r|r kg·m; N_* likewise (one length unit more). Main dimensions in m.
    """
    m: float
    I_z: float
    x_G: float
    X_udot: float
    Y_vdot: float
    Y_rdot: float
    N_vdot: float
    N_rdot: float
    X_uu: float
    Y_uv: float
    Y_vv: float
    Y_rv: float
    Y_ur: float
    Y_vr: float
    Y_rr: float
    N_uv: float
    N_vv: float
    N_rv: float
    N_ur: float
    N_vr: float
    N_rr: float
    length_m: float = 13.78
    beam_m: float = 2.38
    draught_m: float = 0.86
    displacement_m3: float = 22.83


BLUE_LADY = HullParameters(
    # Tomera 2016, Table 2 (full load); main dimensions from §2 of the paper.
    m=22_934.4, I_z=436_830.2, x_G=0.0,
    X_udot=-730.5, Y_vdot=-18_961.8, Y_rdot=-183_519.1, N_vdot=0.0, N_rdot=0.0,
    X_uu=193.9,
    Y_uv=2_350.9, Y_vv=6_859.9, Y_rv=29_634.8, Y_ur=-7_841.9, Y_vr=-18_521.8, Y_rr=-12_502.0,
    N_uv=0.0, N_vv=0.0, N_rv=-40_007.0, N_ur=55_614.0, N_vr=12_502.0, N_rr=843_900.0,
)


@dataclass(frozen=True, slots=True)
class HullTerms:
    """Constants derived once per hull: the mass matrix entries and the inverse of its sway–yaw block."""
    m11: float
    m22: float
    m23: float
    m32: float
    m33: float
    inv22: float
    inv23: float
    inv32: float
    inv33: float
    mass_matrix: np.ndarray


@functools.lru_cache(maxsize=16)
def hull_terms(hull: HullParameters) -> HullTerms:
    """M of eq. 8 and the inverse of its 2×2 sway–yaw block, computed once per hull (cached)."""
    m11 = hull.m - hull.X_udot
    m22 = hull.m - hull.Y_vdot
    m23 = hull.m * hull.x_G - hull.Y_rdot
    m32 = hull.m * hull.x_G - hull.N_vdot
    m33 = hull.I_z - hull.N_rdot
    det = m22 * m33 - m23 * m32
    mass_matrix = np.array([[m11, 0.0, 0.0], [0.0, m22, m23], [0.0, m32, m33]])
    mass_matrix.setflags(write=False)
    return HullTerms(m11, m22, m23, m32, m33, m33 / det, -m23 / det, -m32 / det, m22 / det, mass_matrix)


def damping_matrix(nu: np.ndarray, hull: HullParameters) -> np.ndarray:
    """D(ν) of eq. 10 with the entries as listed (no minus sign; see the module docstring)."""
    u, v, r = (abs(float(x)) for x in nu)
    d11 = hull.X_uu * u
    d22 = hull.Y_uv * u + hull.Y_vv * v + hull.Y_rv * r
    d23 = hull.Y_ur * u + hull.Y_vr * v + hull.Y_rr * r
    d32 = hull.N_uv * u + hull.N_vv * v + hull.N_rv * r
    d33 = hull.N_ur * u + hull.N_vr * v + hull.N_rr * r
    return np.array([[d11, 0.0, 0.0], [0.0, d22, d23], [0.0, d32, d33]])


def coriolis_matrix(nu: np.ndarray, hull: HullParameters) -> np.ndarray:
    """C(ν) of eq. 9 (rigid body plus added mass)."""
    u, v, r = (float(x) for x in nu)
    c31 = hull.m * (hull.x_G * r + v) - hull.Y_vdot * v - hull.Y_rdot * r
    c23 = (hull.m - hull.X_udot) * u
    return np.array([[0.0, 0.0, -c31], [0.0, 0.0, c23], [c31, -c23, 0.0]])


def relative_accelerations(terms: HullTerms, hull: HullParameters, u: float, v: float, r: float,
                           tau_x: float, tau_y: float, tau_n: float) -> tuple[float, float, float]:
    """ν̇_r = M⁻¹ (τ − C(ν_r) ν_r − D(ν_r) ν_r) on plain floats (u, v m/s; r rad/s; τ N, N·m).

    The plant's inner loop calls this directly; it is the same arithmetic as ``coriolis_matrix`` and
    ``damping_matrix`` written out, so the per-step cost stays a few microseconds.
    """
    au, av, ar = abs(u), abs(v), abs(r)
    c31 = hull.m * (hull.x_G * r + v) - hull.Y_vdot * v - hull.Y_rdot * r
    c23 = terms.m11 * u
    d22 = hull.Y_uv * au + hull.Y_vv * av + hull.Y_rv * ar
    d23 = hull.Y_ur * au + hull.Y_vr * av + hull.Y_rr * ar
    d32 = hull.N_uv * au + hull.N_vv * av + hull.N_rv * ar
    d33 = hull.N_ur * au + hull.N_vr * av + hull.N_rr * ar
    rhs_x = tau_x + c31 * r - hull.X_uu * au * u
    rhs_y = tau_y - c23 * r - d22 * v - d23 * r
    rhs_n = tau_n - c31 * u + c23 * v - d32 * v - d33 * r
    return (rhs_x / terms.m11,
            terms.inv22 * rhs_y + terms.inv23 * rhs_n,
            terms.inv32 * rhs_y + terms.inv33 * rhs_n)


def dynamics(eta: np.ndarray, nu: np.ndarray, tau: np.ndarray, hull: HullParameters = BLUE_LADY,
             nu_current: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Time derivatives of the 3-DOF state (Tomera 2016 eq. 7–10).

    Args:
        eta: [x_north m, y_east m, ψ rad].
        nu: absolute body velocities [u m/s, v m/s, r rad/s] (over ground).
        tau: control and environmental forces [X N, Y N, N N·m] in body axes.
        hull: model parameters (default Table 2).
        nu_current: body-frame current velocity [u_c, v_c, 0] m/s at this instant,
            R(ψ)ᵀ [V_N, V_E, 0] of a constant NED current (see ``current_in_body``); None for still water.

    Returns:
        (η̇, ν̇): η̇ = R(ψ) ν in m/s, m/s, rad/s; ν̇ in m/s², m/s², rad/s².
    """
    terms = hull_terms(hull)
    u, v, r = float(nu[0]), float(nu[1]), float(nu[2])
    u_c = v_c = 0.0
    if nu_current is not None:
        u_c, v_c = float(nu_current[0]), float(nu_current[1])
    du, dv, dr = relative_accelerations(terms, hull, u - u_c, v - v_c, r,
                                        float(tau[0]), float(tau[1]), float(tau[2]))
    eta_dot = rotation_body_to_ned(float(eta[2])) @ np.array([u, v, r])
    # the NED current is constant, so its body components turn with the hull: ν̇_c = [r v_c, −r u_c, 0]
    nu_dot = np.array([du + r * v_c, dv - r * u_c, dr])
    return eta_dot, nu_dot


def current_in_body(psi_rad: float, current_north_m_s: float, current_east_m_s: float) -> np.ndarray:
    """ν_c = R(ψ)ᵀ [V_N, V_E, 0]: a constant NED current in body axes (m/s)."""
    c, s = math.cos(psi_rad), math.sin(psi_rad)
    return np.array([c * current_north_m_s + s * current_east_m_s,
                     -s * current_north_m_s + c * current_east_m_s, 0.0])
