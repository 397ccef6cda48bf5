"""The bumps' derivatives written out in hil/ident/bumps.py are sympy's own, text and numbers: the
default identification (which no longer imports sympy) computes what it computed with sympy."""
import inspect

import numpy as np
import pytest
import sympy

from hil.ident.bumps import DERIVATIVES
from hil.ident.functions import BumpShape, Shape, bump_shape

S = sympy.Symbol("s", real=True)
PROBE = np.concatenate([np.linspace(0.0, 1.0, 1001), np.random.default_rng(24).uniform(0.0, 1.0, 1000)])


def sympy_derivative(power: int, order: int):
    expr = sympy.expand((4 * S * (1 - S)) ** power)
    return sympy.lambdify(S, sympy.diff(expr, S, order) if order else expr, modules="numpy")


def returned_expression(fn) -> str:
    return inspect.getsource(fn).strip().splitlines()[-1].strip()


@pytest.mark.parametrize(("power", "order"), sorted(DERIVATIVES))
def test_each_written_derivative_is_the_code_sympy_prints_and_gives_its_numbers(power, order):
    reference = sympy_derivative(power, order)
    assert returned_expression(DERIVATIVES[(power, order)]) == returned_expression(reference)
    assert np.array_equal(np.broadcast_to(np.asarray(DERIVATIVES[(power, order)](PROBE), float), PROBE.shape),
                          np.broadcast_to(np.asarray(reference(PROBE), float), PROBE.shape))


def test_the_table_covers_the_default_bumps_of_every_model():
    # default_bump_power(degree) = degree + 2 for degrees 1 (r form) to 3 (nomoto2), orders 0..degree
    assert {(degree + 2, order) for degree in (1, 2, 3) for order in range(degree + 1)} <= set(DERIVATIVES)


@pytest.mark.parametrize("power", [2, 3, 4, 5, 6, 7, 8])
def test_a_bump_shape_is_the_sympy_shape_it_replaces_written_out_or_not(power):
    written = bump_shape(power)
    derived = Shape(sympy.expand((4 * S * (1 - S)) ** power), f"(4s(1-s))^{power}")
    assert isinstance(written, BumpShape)
    assert (written.label, written.polynomial_degree) == (derived.label, derived.polynomial_degree)
    for order in range(power + 2):  # past the table's last order for every power: sympy's own then
        assert np.array_equal(written.derivative(order)(PROBE), derived.derivative(order)(PROBE))
    assert sympy.simplify(written.expr - derived.expr) == 0
