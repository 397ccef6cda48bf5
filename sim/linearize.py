"""Linear models of the Blue Lady: hydrodynamic derivatives, Davidson–Schiff sway–yaw, Nomoto.

Usage::

    A1, B1 = sway_yaw_matrices(TABLE3, BLUE_LADY, 0.5)
    K, T1, T2, T3 = nomoto_second_order(A1, B1)

Linearized model at u0 (Tomera 2016, eq. 11–19)::

    surge:     (m − X_u̇) u̇ − X_u u − (m − Y_v̇) v r − (m x_G − Y_ṙ) r² = X_n n
    sway–yaw:  M1 ν̇1 + N(u0) ν1 = B δ,   ν1 = [v m/s, r rad/s],  δ rad
               M1 = [[m − Y_v̇, m x_G − Y_ṙ], [m x_G − N_v̇, I_z − N_ṙ]]
               N(u0) = [[−Y_v, −Y_r + (m − X_u̇) u0], [−N_v + (X_u̇ − Y_v̇) u0, −N_r + (m x_G − Y_ṙ) u0]]
               B = [−Y_δ, −N_δ];  A1 = −M1⁻¹ N(u0),  B1 = M1⁻¹ B

Yaw-rate transfer function and Nomoto models (eq. 34–38)::

    r/δ = (b1 s + b0) / (s² + a1 s + a0) = K (1 + T3 s) / ((1 + T1 s)(1 + T2 s)),  T = T1 + T2 − T3

Derivatives from Table 2 (``derivatives_from_hull``): the paper writes eq. 11 in total variables and
its Table 3 is the quasi-linear reading of D(ν0) at ν0 = [u0, 0, 0]: X_u = −X_|u|u |u0|,
Y_v = −Y_|u|v |u0|, Y_r = −Y_|u|r |u0|, N_v = −N_|u|v |u0|, N_r = −N_|u|r |u0|. At u0 = 0.5 m/s this gives
X_u = −96.95, Y_v = −1175.45, Y_r = 3920.95, N_r = −27 807, all within 2 % of Table 3, and N_v = 0
because Table 2 has N_|u|v = 0 (Table 3's N_v = 196.2 cannot come from Table 2). For sway and yaw
the quasi-linear coefficient equals the tangent (perturbation) derivative, since the |v|, |r| terms
vanish to first order at v = r = 0; for surge the tangent of X_|u|u u|u| is twice X_u (−193.9).

Numerical linearization (``linearize_plant``): central differences of the simulator's own right-hand
side (``BlueLadyPlant.state_derivative``, the code the RK4 runs) about the steady state ν0 = [u0, 0, 0],
δ = 0, n0 = f(u0), in still water. The sway–yaw derivatives are recovered from the Jacobian by
removing the known Coriolis terms of N(u0); X_u is the paper's quasi-linear one (surge damping force
at u0 over u0, from the plant with zero thrust); Y_δ, N_δ, X_n are the Jacobian of the actuator forces.
The surge perturbation derivatives (hull tangent −2 X_|u|u u0, thrust ∂T/∂u) are reported beside them.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.blue_lady import BLUE_LADY, HullParameters, hull_terms


@dataclass(frozen=True, slots=True)
class LinearDerivatives:
    """Linear hydrodynamic and control derivatives (Tomera 2016, Table 3; δ in rad, n in propeller units).

    X_u kg/s, Y_v kg/s, Y_r kg·m/s, N_v kg·m/s, N_r kg·m²/s; Y_δ N/rad, N_δ N·m/rad, X_n N per unit n.
    Y_δ, N_δ carry the paper's sign: the rudder force on the hull is −Y_δ δ, −N_δ δ (B = [−Y_δ, −N_δ]).
    """
    X_u: float
    Y_v: float
    Y_r: float
    N_v: float
    N_r: float
    Y_delta: float
    N_delta: float
    X_n: float


TABLE3 = LinearDerivatives(  # Tomera 2016, Table 3 (u0 = 0.5 m/s)
    X_u=-97.2, Y_v=-1_192.9, Y_r=3_970.1, N_v=196.2, N_r=-27_910.80,
    Y_delta=-115.50, N_delta=471.70, X_n=1.96,
)


def derivatives_from_hull(hull: HullParameters = BLUE_LADY, u0_m_s: float = 0.5,
                          propulsion=None) -> LinearDerivatives:
    """Analytic linearization of the Table 2 model at ν0 = [u0, 0, 0] (see the module docstring).

    The control derivatives Y_δ, N_δ, X_n come from the actuator force model ``propulsion``
    (a ``sim.actuators.PropulsionModel``; default the Blue Lady's) at the steady state n = f(u0).
    """
    from sim import actuators  # local import: actuators depends on the hull model, not on this module
    model = actuators.BLUE_LADY_PROPULSION if propulsion is None else propulsion
    speed = abs(u0_m_s)
    y_delta, n_delta, x_n = actuators.control_derivatives(model, u0_m_s, hull)
    return LinearDerivatives(
        X_u=-hull.X_uu * speed,
        Y_v=-hull.Y_uv * speed,
        Y_r=-hull.Y_ur * speed,
        N_v=-hull.N_uv * speed + 0.0,  # + 0.0: Table 2's N_|u|v = 0 gives 0.0, not −0.0
        N_r=-hull.N_ur * speed,
        Y_delta=y_delta, N_delta=n_delta, X_n=x_n,
    )


def sway_yaw_matrices(derivs: LinearDerivatives, hull: HullParameters = BLUE_LADY,
                      u0_m_s: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """Davidson–Schiff sway–yaw model ν̇1 = A1 ν1 + B1 δ (eq. 17–19).

    State ν1 = [v m/s, r rad/s], input δ rad (positive turns the bow to port).
    Returns A1 (2×2) and B1 (shape (2,); use ``B1[:, None]`` for a column).
    """
    m1 = np.array([[hull.m - hull.Y_vdot, hull.m * hull.x_G - hull.Y_rdot],
                   [hull.m * hull.x_G - hull.N_vdot, hull.I_z - hull.N_rdot]])
    n_u0 = np.array([
        [-derivs.Y_v, -derivs.Y_r + (hull.m - hull.X_udot) * u0_m_s],
        [-derivs.N_v + (hull.X_udot - hull.Y_vdot) * u0_m_s,
         -derivs.N_r + (hull.m * hull.x_G - hull.Y_rdot) * u0_m_s],
    ])
    b = np.array([-derivs.Y_delta, -derivs.N_delta])
    a1 = -np.linalg.solve(m1, n_u0)
    b1 = np.linalg.solve(m1, b)
    return a1, b1


def yaw_rate_transfer_function(a1: np.ndarray, b1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """r/δ of the sway–yaw model: (num, den) coefficients, highest power first (1/s per rad).

    r/δ = (b_r s + (a_rv b_v − a_vv b_r)) / (s² − tr(A1) s + det(A1)).
    """
    a1 = np.asarray(a1, dtype=float)
    b_v, b_r = (float(x) for x in np.ravel(b1))
    num = np.array([b_r, a1[1, 0] * b_v - a1[0, 0] * b_r])
    den = np.array([1.0, -float(np.trace(a1)), float(np.linalg.det(a1))])
    return num, den


def nomoto_second_order(a1: np.ndarray, b1: np.ndarray) -> tuple[float, float, float, float]:
    """Second-order Nomoto (K 1/s, T1 s, T2 s, T3 s) of r/δ, T1 ≥ T2 (eq. 34–38).

    K = b0/a0, T1 T2 = 1/a0, T1 + T2 = a1/a0, T3 = b1/b0. K is negative for the Blue Lady because
    positive δ turns the bow to port (r < 0). Raises ValueError if the poles are not real.
    """
    num, den = yaw_rate_transfer_function(a1, b1)
    a0 = den[2]
    product = 1.0 / a0
    total = den[1] / a0
    disc = total * total - 4.0 * product
    if disc < 0.0 or product <= 0.0:
        raise ValueError(f"sway-yaw poles are not real and stable (den = {den})")
    root = math.sqrt(disc)
    t1 = 0.5 * (total + root)
    t2 = 0.5 * (total - root)
    gain = num[1] / a0
    t3 = num[0] / num[1]
    return float(gain), float(t1), float(t2), float(t3)


def nomoto_first_order(a1: np.ndarray, b1: np.ndarray) -> tuple[float, float]:
    """First-order Nomoto (K 1/s, T s) with T = T1 + T2 − T3 (eq. 38)."""
    gain, t1, t2, t3 = nomoto_second_order(a1, b1)
    return gain, t1 + t2 - t3


@dataclass(frozen=True, slots=True)
class PlantLinearization:
    """Linearization of the nonlinear plant about ν0 = [u0, 0, 0], δ = 0, n0 = f(u0), still water.

    nu_jacobian: ∂ν̇/∂ν (3×3, ν = [u m/s, v m/s, r rad/s]); input_jacobian: ∂ν̇/∂[δ rad, n] (3×2).
    derivatives: Table 3's quantities in the paper's convention (module docstring).
    surge_hull_tangent: ∂(−X_|u|u u|u|)/∂u (kg/s); surge_thrust_tangent: ∂T/∂u at (n0, u0) (kg/s);
    their sum times 1/(m − X_u̇) is nu_jacobian[0, 0].
    """
    u0_m_s: float
    propeller0: float
    nu_jacobian: np.ndarray
    input_jacobian: np.ndarray
    derivatives: LinearDerivatives
    surge_hull_tangent: float
    surge_thrust_tangent: float


def linearize_plant(plant_or_hull=BLUE_LADY, u0_m_s: float = 0.5) -> PlantLinearization:
    """Numerical Jacobian linearization of the simulator at u0 (m/s).

    plant_or_hull: a ``sim.plant.BlueLadyPlant`` (its hull and actuators are used, its state and
    environment are not touched) or a ``HullParameters`` (default actuators).
    """
    from sim.plant import BlueLadyPlant  # local import: the plant module imports nothing from here
    if isinstance(plant_or_hull, BlueLadyPlant):
        plant = BlueLadyPlant(hull=plant_or_hull.hull, actuators=plant_or_hull.actuators,
                              step_s=plant_or_hull.step_s)
    else:
        plant = BlueLadyPlant(hull=plant_or_hull)
    hull = plant.hull
    terms = hull_terms(hull)
    n0 = plant.steady_state_propeller(u0_m_s)
    operating = np.array([u0_m_s, 0.0, 0.0, 0.0, n0])  # u, v, r, δ, n

    def accelerations(x: np.ndarray) -> np.ndarray:
        return np.array(plant.state_derivative(0.0, x[0], x[1], x[2], x[3], x[4])[3:])

    # small v, r steps: the |v|v, |r|r terms bias a central difference by Y_|v|v·h
    steps = np.array([1e-6, 1e-8, 1e-9, 1e-6, 1e-4])
    jacobian = np.empty((3, 5))
    for column, step in enumerate(steps):
        offset = np.zeros(5)
        offset[column] = step
        jacobian[:, column] = (accelerations(operating + offset)
                               - accelerations(operating - offset)) / (2.0 * step)
    force_jacobian = terms.mass_matrix @ jacobian  # ∂(τ − C ν − D ν)/∂[ν, δ, n]

    model = plant.actuators.propulsion
    shifted = n0 - model.zero_thrust_propeller
    thrust_tangent = -model.thrust_nu * abs(shifted)  # ∂T/∂u, analytic: the plant's is inside jacobian
    zero_thrust_decel = plant.state_derivative(0.0, u0_m_s, 0.0, 0.0, 0.0, model.zero_thrust_propeller)[3]
    derivatives = LinearDerivatives(
        X_u=float(terms.m11 * zero_thrust_decel / u0_m_s),
        Y_v=float(force_jacobian[1, 1]),
        Y_r=float(force_jacobian[1, 2] + (hull.m - hull.X_udot) * u0_m_s),
        N_v=float(force_jacobian[2, 1] + (hull.X_udot - hull.Y_vdot) * u0_m_s),
        N_r=float(force_jacobian[2, 2] + (hull.m * hull.x_G - hull.Y_rdot) * u0_m_s),
        Y_delta=float(-force_jacobian[1, 3]),
        N_delta=float(-force_jacobian[2, 3]),
        X_n=float(force_jacobian[0, 4]),
    )
    return PlantLinearization(
        u0_m_s=u0_m_s, propeller0=n0, nu_jacobian=jacobian[:, :3], input_jacobian=jacobian[:, 3:],
        derivatives=derivatives, surge_hull_tangent=float(force_jacobian[0, 0] - thrust_tangent),
        surge_thrust_tangent=thrust_tangent,
    )
