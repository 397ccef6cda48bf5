"""Tables 1 and 2 of Wysocki (identification paper) reproduced from exact responses.

The paper's r(t) was a numerical ODE solution, hence its small departures; with the exact responses
of sim/nomoto.py every function set must return the true Mariner figures to 1e-5 relative.
Figures copied from the paper: Example 1 (eq. 20, 22, Table 1), Example 2 (eq. 26, 27, Table 2).
"""
import numpy as np
import pytest

from hil.ident.nomoto import Segment, identify
from sim.nomoto import (
    NomotoFirstOrder,
    NomotoSecondOrder,
    exponential_response,
    exponential_rudder_deg,
    ramp_step_response,
    ramp_step_rudder_deg,
)

# Eq. (20) and (26): Mariner-class vessel.
K_TRUE, T_TRUE = 0.1830, 105.64
T1_TRUE, T2_TRUE, T3_TRUE = 7.91, 116.28, 18.55
# Window [0, 20] s of both examples; 1 ms samples keep the piecewise-linear interpolant of the
# exact response within ~1e-9 of it (and t = 5 s, the ramp's end, is a sample).
T_S = np.linspace(0.0, 20.0, 20001)

TABLE_1 = [  # modulating functions of Table 1 (k = 2, 2, 3)
    ["t*(t-20)*exp(-t)", "t*sin(t-20)"],
    ["sin(t*(t-20))**2", "((1-cos(t))*(1-cos(t-20)))**2"],
    ["(t-20)*sin(t)", "t*sin(t-20)", "cos(0.1*pi*t)+cos(0.2*pi*t)-2"],
]
TABLE_2 = [  # Table 2, rows k = 4 and 5 as printed; row 6's sixth function is illegible:
    ["sin(t*(t-20))**2", "((1-cos(t))*(1-cos(t-20)))**2", "(t*(1-cos(t-20)))**2", "(t*sin(t-20))**2"],
    ["exp(-t)*(t*(t-20))**2", "(t*sin(t-20))**2", "((t-20)*sin(t))**2", "(sin(t)*sin(t-20))**2",
     "(cos(0.1*pi*t)-1)**2"],
    # the five legible functions of row 6 plus [t sin(t−20)]² (our choice, from row 4).
    ["(cos(0.1*pi*t)+cos(0.2*pi*t)-2)**2", "exp(-t)*(t*(t-20))**2", "(cos(0.1*pi*t)-1)**2",
     "((t-20)*sin(t))**2", "(sin(t)*sin(t-20))**2", "(t*sin(t-20))**2"],
]


@pytest.fixture(scope="module")
def example_1():
    r, psi = ramp_step_response(NomotoFirstOrder(K_TRUE, T_TRUE), T_S)
    return ramp_step_rudder_deg(T_S), r, psi


@pytest.fixture(scope="module")
def example_2():
    r, psi = exponential_response(NomotoSecondOrder(K_TRUE, T1_TRUE, T2_TRUE, T3_TRUE), T_S)
    return exponential_rudder_deg(T_S), r, psi


@pytest.mark.parametrize("functions", TABLE_1, ids=["row1", "row2", "row3"])
def test_table_1_first_order(example_1, functions):
    delta, r, _ = example_1
    result = identify([Segment(T_S, delta, r)], order=1, output="r", functions=functions)
    assert result.K == pytest.approx(K_TRUE, rel=1e-5)
    assert result.T == pytest.approx(T_TRUE, rel=1e-5)
    # Table 1: a0 = 5.46448 = 1/K, a1 = 577.268 = T/K
    assert result.alpha == pytest.approx([1 / K_TRUE, T_TRUE / K_TRUE], rel=1e-5)
    assert result.model == "nomoto1" and result.window == [0.0, 20.0]


def test_table_1_first_row_residual(example_1):
    """k = 2 functions for 2 unknowns: J_f is rounding only (Table 1 prints 7.10543e−15)."""
    delta, r, _ = example_1
    result = identify([Segment(T_S, delta, r)], functions=TABLE_1[0])
    assert result.J_f <= 1e-13


def test_table_1_third_row_residual_small(example_1):
    """k = 3 > 2: a true least-squares residual, small for an exact response."""
    delta, r, _ = example_1
    result = identify([Segment(T_S, delta, r)], functions=TABLE_1[2])
    assert 0.0 < result.J_f < 1e-4


@pytest.mark.parametrize("functions", TABLE_2, ids=["k4", "k5", "k6"])
def test_table_2_second_order(example_2, functions):
    delta, r, _ = example_2
    result = identify([Segment(T_S, delta, r)], order=2, output="r", functions=functions)
    assert result.model == "nomoto2"
    assert result.K == pytest.approx(K_TRUE, rel=1e-5)
    assert result.T1 == pytest.approx(T1_TRUE, rel=1e-5)
    assert result.T2 == pytest.approx(T2_TRUE, rel=1e-5)
    assert result.T3 == pytest.approx(T3_TRUE, rel=1e-5)
    assert result.T == pytest.approx(T1_TRUE + T2_TRUE - T3_TRUE, rel=1e-5)  # eq. (25)
    # Table 2 header: a0 = 1/K, a1 = (T1 + T2)/K, a2 = T1 T2 / K, b1 = T3
    expected = [1 / K_TRUE, (T1_TRUE + T2_TRUE) / K_TRUE, T1_TRUE * T2_TRUE / K_TRUE, T3_TRUE]
    assert result.alpha == pytest.approx(expected, rel=1e-5)


def test_normal_equations_agree_with_lstsq(example_2):
    """The paper's normal equations (eq. 17–18) give the same α on well-posed data."""
    delta, r, _ = example_2
    seg = [Segment(T_S, delta, r)]
    lstsq = identify(seg, order=2, functions=TABLE_2[1])
    normal = identify(seg, order=2, functions=TABLE_2[1], solver="normal")
    assert normal.alpha == pytest.approx(lstsq.alpha, rel=1e-7)
    assert normal.gram_condition == pytest.approx(lstsq.gram_condition, rel=1e-9)
    assert lstsq.gram_condition > lstsq.condition  # scaling helps: the Gram matrix squares it


def test_built_in_families_recover_example_1(example_1):
    delta, r, _ = example_1
    for family in ("compact", "loeb-cahen", "hartley"):
        result = identify([Segment(T_S, delta, r)], family=family)
        assert result.K == pytest.approx(K_TRUE, rel=1e-5), family
        assert result.T == pytest.approx(T_TRUE, rel=1e-5), family
