"""Modulating functions: safe parsing, exact derivatives, eq. (2) end conditions, families, quadrature."""
import math

import numpy as np
import pytest
import scipy.integrate

from hil.ident.functions import (
    ModulatingFunctionError,
    compact_support_family,
    expression_function,
    hartley_family,
    loeb_cahen_family,
    parse_expression,
)
from hil.ident.modulating import IdentificationError, hat_moments, moment_matrices

WINDOW = (0.0, 20.0)


@pytest.mark.parametrize("text", [
    "__import__('os').system('echo hacked')",
    "().__class__.__bases__[0].__subclasses__()",
    "t.__class__",
    "open('/etc/passwd')",
    "eval('1')",
    "lambda: 1",
    "sin(t, foo=1)",
    "[t for t in range(3)]",
    "'abc'",
    "t if t else 1",
    "x * t",
    "t ^ 2",
    "sin",
])
def test_unsafe_or_foreign_text_is_refused(text):
    with pytest.raises(ModulatingFunctionError):
        parse_expression(text)


def test_refusal_messages_say_why():
    with pytest.raises(ModulatingFunctionError, match="__import__.*not allowed"):
        parse_expression("__import__('os')")
    with pytest.raises(ModulatingFunctionError, match=r"use \*\* for powers"):
        parse_expression("t^2")
    with pytest.raises(ModulatingFunctionError, match="unknown name 'x'"):
        parse_expression("x*t")


def test_derivatives_are_exact():
    f = expression_function("t*(t-20)*exp(-t)", WINDOW, degree=1)
    t = np.linspace(0.5, 19.5, 7)
    # d/dt [t (t − 20) e^{−t}] = (2t − 20) e^{−t} − t (t − 20) e^{−t}
    expected = (2 * t - 20) * np.exp(-t) - t * (t - 20) * np.exp(-t)
    assert f.derivative(1, t) == pytest.approx(expected, rel=1e-12)
    # second derivative: (2 − 2(2t − 20) + t(t − 20)) e^{−t}
    expected2 = (2 - 2 * (2 * t - 20) + t * (t - 20)) * np.exp(-t)
    assert f.derivative(2, t) == pytest.approx(expected2, rel=1e-11)


def test_literal_decimals_stay_exact_for_end_conditions():
    # cos(0.1 π t) − 1 vanishes at t = 20 only if 0.1 is read as 1/10.
    f = expression_function("cos(0.1*pi*t)-1", WINDOW, degree=1)
    assert f.derivative(0, np.array([20.0]))[0] == pytest.approx(0.0, abs=1e-15)


def test_end_condition_failure_names_function_and_derivative():
    # t (t − 20) e^{−t} is of degree 1 only: its derivative is −20 at t = 0.
    with pytest.raises(ModulatingFunctionError, match=r"t\*\(t-20\)\*exp\(-t\).*derivative 1 at t0"):
        expression_function("t*(t-20)*exp(-t)", WINDOW, degree=2)
    with pytest.raises(ModulatingFunctionError, match="derivative 0 at tk"):
        expression_function("t*sin(t)", WINDOW, degree=1)


def test_identically_zero_function_is_refused():
    with pytest.raises(ModulatingFunctionError, match="vanishes identically"):
        expression_function("0*t", WINDOW, degree=1)


@pytest.mark.parametrize("degree", [1, 2, 3])
def test_families_meet_eq_2(degree):
    families = [compact_support_family(WINDOW, degree), loeb_cahen_family(WINDOW, degree, 4),
                hartley_family(WINDOW, degree, 4)]
    for functions in families:
        for f in functions:
            a, b = f.support_s
            assert WINDOW[0] <= a < b <= WINDOW[1]
            scale = max(np.max(np.abs(f.derivative(i, np.linspace(a, b, 501)))) for i in range(degree))
            for i in range(degree):
                ends = f.derivative(i, np.array([a, b]))
                assert np.all(np.abs(ends) <= 1e-9 * scale), (f.label, i)
            assert np.max(np.abs(f.derivative(degree, np.linspace(a, b, 501)))) > 0


def test_compact_family_covers_window_with_overlap():
    functions = compact_support_family((0.0, 100.0), degree=1, width_s=20.0)
    starts = [f.support_s[0] for f in functions]
    assert starts[0] == 0.0 and functions[-1].support_s[1] == pytest.approx(100.0)
    assert np.allclose(np.diff(starts), 5.0)  # stride = width/4 (overlap 0.75)
    snapped = compact_support_family((0.0, 100.0), degree=1, width_s=20.03, grid_step_s=0.1)
    for f in snapped:
        assert math.isclose(f.support_s[0] * 10, round(f.support_s[0] * 10), abs_tol=1e-9)


def test_quadrature_is_exact_for_piecewise_linear_signals():
    """∫ f' x dt with x the linear interpolant of irregular samples, against adaptive quadrature."""
    rng = np.random.default_rng(3)
    t = np.sort(np.concatenate([[0.0, 20.0], rng.uniform(0.0, 20.0, 60)]))
    x = rng.standard_normal(t.size)
    f = expression_function("sin(t*(t-20))**2", WINDOW, degree=2)
    lo, moments = hat_moments(t, f, max_order=2, nodes=12)
    for order in range(3):
        ours = moments[order] @ x[lo:lo + moments.shape[1]]
        pieces = [scipy.integrate.quad(lambda s: float(f.derivative(order, np.array([s]))[0])
                                       * np.interp(s, t, x), t[j], t[j + 1], epsabs=1e-12,
                                       epsrel=1e-10, limit=200)[0] for j in range(t.size - 1)]
        assert ours == pytest.approx(sum(pieces), rel=1e-9, abs=1e-9)


def test_bump_quadrature_exact_with_default_nodes():
    """A polynomial bump of degree 2p times a linear piece is integrated exactly by p + 1 nodes."""
    t = np.linspace(0.0, 20.0, 41)
    x = t ** 2  # its interpolant is not t², but the moments of 1 and t are exact:
    (f,) = compact_support_family(WINDOW, degree=2, count=1, width_s=20.0)
    w = moment_matrices(t, [f], max_order=0)[0].toarray()[0]
    # ∫_0^20 (4 s (1 − s))^4 dt, s = t/20, = 20 · 4^4 · B(5, 5) = 20 · 256 / 630
    assert w.sum() == pytest.approx(20 * 256 / 630, rel=1e-13)
    assert w @ t == pytest.approx(10 * 20 * 256 / 630, rel=1e-13)  # symmetric about t = 10
    assert np.isfinite(w @ x)


def test_support_outside_data_is_refused():
    f = expression_function("t*(t-20)", WINDOW, degree=1)
    with pytest.raises(IdentificationError, match="outside the data"):
        hat_moments(np.linspace(0.0, 10.0, 101), f, max_order=1)


def test_shared_moments_of_translates_match_direct_quadrature():
    """The uniform-grid shortcut (one quadrature for all translates) changes nothing."""
    t = np.linspace(0.0, 300.0, 3001)
    functions = compact_support_family((0.0, 300.0), degree=2, width_s=60.0, grid_step_s=0.1)
    shared = moment_matrices(t, functions, max_order=2)
    for nu, f in enumerate(functions):
        lo, direct = hat_moments(t, f, max_order=2)
        for order in range(3):
            row = shared[order].getrow(nu).toarray()[0]
            assert np.allclose(row[lo:lo + direct.shape[1]], direct[order], rtol=1e-9, atol=1e-12)
            assert np.count_nonzero(row) <= direct.shape[1]
