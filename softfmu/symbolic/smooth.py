"""Entire functions of w = x² used by the constant-curvature maps (model.md §1).

Each function is written as a power series in w below ``W_SWITCH`` and by its closed form
above it.  The closed form is evaluated at ``fmax(w, W_SWITCH)`` and the series at
``fmin(w, W_SWITCH)`` so that neither branch ever produces inf/NaN, not even in the
derivatives CasADi builds through them (the "double where" rule).  Enough terms are kept
that the truncation error at the switch (|x| = 1) is below 1e-17.
"""

from __future__ import annotations

from collections.abc import Callable
from math import factorial

import casadi as ca

#: series used for w = x² < W_SWITCH, i.e. |x| < 1
W_SWITCH = 1.0
_TERMS = 12

SX = ca.SX


def _piecewise(w: SX, coeffs: list[float], exact: Callable[[SX], SX]) -> SX:
    ws = ca.fmin(w, W_SWITCH)
    series: SX = SX(coeffs[-1])
    for c in reversed(coeffs[:-1]):
        series = series * ws + c
    x = ca.sqrt(ca.fmax(w, W_SWITCH))
    return ca.if_else(w < W_SWITCH, series, exact(x))


def sinc_w(w: SX) -> SX:
    """sinc(√w) = sin x / x."""
    coeffs = [(-1) ** k / factorial(2 * k + 1) for k in range(_TERMS)]
    return _piecewise(w, coeffs, lambda x: ca.sin(x) / x)


def cos_w(w: SX) -> SX:
    """cos(√w) (entire in w; no switch needed beyond the shared rule)."""
    coeffs = [(-1) ** k / factorial(2 * k) for k in range(_TERMS)]
    return _piecewise(w, coeffs, ca.cos)


def g_w(w: SX) -> SX:
    """g(x) = (x − sin x)/x³ = (1 − sinc x)/x²."""
    coeffs = [(-1) ** k / factorial(2 * k + 3) for k in range(_TERMS)]
    return _piecewise(w, coeffs, lambda x: (x - ca.sin(x)) / x**3)


def u_w(w: SX) -> SX:
    """u(x) = (sinc x − cos x)/x²."""
    coeffs = [(-1) ** (k + 1) * 2 * k / factorial(2 * k + 1) for k in range(1, _TERMS + 1)]
    return _piecewise(w, coeffs, lambda x: (ca.sin(x) / x - ca.cos(x)) / x**2)
