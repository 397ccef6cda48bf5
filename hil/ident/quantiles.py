"""The two distribution values the identification needs: the Student-t quantile of its 95 %
intervals and the χ² tail of its whiteness test.

They are the special functions scipy.stats calls for them (``t.ppf`` is ``stdtrit``, ``chi2.sf`` is
``chdtrc``), called directly: the same numbers to the bit (tests/test_ident_quantiles.py), without
importing scipy.stats, which takes longer than `hil identify`'s whole estimate.
"""
from __future__ import annotations

import math

import numpy as np
import scipy.special


def t_quantile(probability: float, dof: float):
    """scipy.stats.t.ppf(probability, dof): the Student-t quantile (NaN for dof <= 0), as a numpy
    float64."""
    return scipy.special.stdtrit(dof, probability)


def chi2_survival(x: float, dof: float):
    """scipy.stats.chi2.sf(x, dof): P(χ²_dof > x), as a numpy float64, with scipy.stats' edges: NaN
    for dof <= 0 or x NaN, 1 for x <= 0."""
    if not dof > 0 or math.isnan(x):
        return np.float64(math.nan)
    if x <= 0:
        return np.float64(1.0)
    return scipy.special.chdtrc(dof, x)
