"""The default modulating functions' shapes (4 s (1 − s))^p and their derivatives, as sympy writes them.

hil.ident.functions derives a shape's derivatives exactly with sympy and lambdifies them to numpy;
for the compact bumps every default identification uses, this module is that code, written out:
each function's body is the expression sympy's lambdify prints for
``diff(expand((4*s*(1 - s))**p), s, order)``, so it computes the same numbers to the bit, and
`hil identify` need not import sympy (a third of a second). tests/test_ident_bumps.py prints them
again with sympy and checks both the text and the numbers. A power or order not here is derived by
sympy as before.
"""


def _power2_order0(s):
    return 16*s**4 - 32*s**3 + 16*s**2


def _power2_order1(s):
    return 64*s**3 - 96*s**2 + 32*s


def _power2_order2(s):
    return 32*(6*s**2 - 6*s + 1)


def _power3_order0(s):
    return -64*s**6 + 192*s**5 - 192*s**4 + 64*s**3


def _power3_order1(s):
    return -384*s**5 + 960*s**4 - 768*s**3 + 192*s**2


def _power3_order2(s):
    return 384*s*(-5*s**3 + 10*s**2 - 6*s + 1)


def _power3_order3(s):
    return 384*(-20*s**3 + 30*s**2 - 12*s + 1)


def _power4_order0(s):
    return 256*s**8 - 1024*s**7 + 1536*s**6 - 1024*s**5 + 256*s**4


def _power4_order1(s):
    return 2048*s**7 - 7168*s**6 + 9216*s**5 - 5120*s**4 + 1024*s**3


def _power4_order2(s):
    return 1024*s**2*(14*s**4 - 42*s**3 + 45*s**2 - 20*s + 3)


def _power4_order3(s):
    return 6144*s*(14*s**4 - 35*s**3 + 30*s**2 - 10*s + 1)


def _power4_order4(s):
    return 6144*(70*s**4 - 140*s**3 + 90*s**2 - 20*s + 1)


def _power5_order0(s):
    return -1024*s**10 + 5120*s**9 - 10240*s**8 + 10240*s**7 - 5120*s**6 + 1024*s**5


def _power5_order1(s):
    return -10240*s**9 + 46080*s**8 - 81920*s**7 + 71680*s**6 - 30720*s**5 + 5120*s**4


def _power5_order2(s):
    return 10240*s**3*(-9*s**5 + 36*s**4 - 56*s**3 + 42*s**2 - 15*s + 2)


def _power5_order3(s):
    return 61440*s**2*(-12*s**5 + 42*s**4 - 56*s**3 + 35*s**2 - 10*s + 1)


def _power5_order4(s):
    return 122880*s*(-42*s**5 + 126*s**4 - 140*s**3 + 70*s**2 - 15*s + 1)


def _power5_order5(s):
    return 122880*(-252*s**5 + 630*s**4 - 560*s**3 + 210*s**2 - 30*s + 1)


def _power6_order0(s):
    return 4096*s**12 - 24576*s**11 + 61440*s**10 - 81920*s**9 + 61440*s**8 - 24576*s**7 + 4096*s**6


def _power6_order1(s):
    return 49152*s**11 - 270336*s**10 + 614400*s**9 - 737280*s**8 + 491520*s**7 - 172032*s**6 + 24576*s**5


def _power6_order2(s):
    return 24576*s**4*(22*s**6 - 110*s**5 + 225*s**4 - 240*s**3 + 140*s**2 - 42*s + 5)


def _power6_order3(s):
    return 245760*s**3*(22*s**6 - 99*s**5 + 180*s**4 - 168*s**3 + 84*s**2 - 21*s + 2)


def _power6_order4(s):
    return 1474560*s**2*(33*s**6 - 132*s**5 + 210*s**4 - 168*s**3 + 70*s**2 - 14*s + 1)


def _power6_order5(s):
    return 2949120*s*(132*s**6 - 462*s**5 + 630*s**4 - 420*s**3 + 140*s**2 - 21*s + 1)


def _power6_order6(s):
    return 2949120*(924*s**6 - 2772*s**5 + 3150*s**4 - 1680*s**3 + 420*s**2 - 42*s + 1)


DERIVATIVES = {
    (2, 0): _power2_order0,
    (2, 1): _power2_order1,
    (2, 2): _power2_order2,
    (3, 0): _power3_order0,
    (3, 1): _power3_order1,
    (3, 2): _power3_order2,
    (3, 3): _power3_order3,
    (4, 0): _power4_order0,
    (4, 1): _power4_order1,
    (4, 2): _power4_order2,
    (4, 3): _power4_order3,
    (4, 4): _power4_order4,
    (5, 0): _power5_order0,
    (5, 1): _power5_order1,
    (5, 2): _power5_order2,
    (5, 3): _power5_order3,
    (5, 4): _power5_order4,
    (5, 5): _power5_order5,
    (6, 0): _power6_order0,
    (6, 1): _power6_order1,
    (6, 2): _power6_order2,
    (6, 3): _power6_order3,
    (6, 4): _power6_order4,
    (6, 5): _power6_order5,
    (6, 6): _power6_order6,
}
"""(p, order) → g⁽ᵒʳᵈᵉʳ⁾ of g(s) = (4 s (1 − s))^p, for p = 2 … 6 and order 0 … p."""
